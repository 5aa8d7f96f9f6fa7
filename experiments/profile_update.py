#!/usr/bin/env python
"""Where one training update's time goes, by XLA op: a ``jax.profiler`` trace of a few
updates of a preset, summed per op as self time (an event's duration less the events
nested in it on the same thread), grouped into matmuls (YNNPACK fusions and dots), other
fusions (elementwise work: the env step, the LSTM's gates, the optimiser), copies and the
rest.  Self times are summed over XLA's threads, which run independent ops side by side,
so the groups' shares are of op time, not of wall time.

    python experiments/profile_update.py [--algo lstm_ppo] [--boats 1024] [--updates 3] [--top 25]
    python experiments/profile_update.py --algo ppo --peer   # rejax's PPO as bench_peers.py builds it

With ``--peer`` the program traced is the peer of ``bench_peers.py`` for ``--algo`` (rejax's
PPO or SAC, one timed call of that script), so the two sides' op groups can be compared.

Op names are those of the compiled module (``jax.jit(update).lower(state).compile().as_text()``
names them too), and ``xN`` is how often an op ran per update: 8 for the learning's 2 epochs x
4 minibatches, 32 for the rollout's steps, 256 for the LSTM's steps within them, 64 for the
dynamics' 2 RK4 sub-steps per env step.
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
import sys
import tempfile
import time

import jax

from usv_jax import machine
from usv_jax.bench import train_side


def self_times(trace_dir: str) -> tuple[collections.Counter, collections.Counter]:
    """(name -> summed self time [us], name -> count) over every thread of the trace."""
    path = sorted(glob.glob(f"{trace_dir}/**/*.trace.json.gz", recursive=True))[-1]
    events = [e for e in json.load(gzip.open(path))["traceEvents"] if e.get("ph") == "X" and "dur" in e]
    threads = collections.defaultdict(list)
    for e in events:
        threads[(e["pid"], e["tid"])].append(e)
    total, count = collections.Counter(), collections.Counter()
    for evs in threads.values():
        evs.sort(key=lambda e: (e["ts"], -e["dur"]))
        stack, nested = [], collections.Counter()
        for i, e in enumerate(evs):
            while stack and evs[stack[-1]]["ts"] + evs[stack[-1]]["dur"] <= e["ts"]:
                stack.pop()
            if stack:
                nested[stack[-1]] += e["dur"]
            stack.append(i)
        for i, e in enumerate(evs):
            total[e["name"]] += e["dur"] - nested[i]
            count[e["name"]] += 1
    return total, count


def group(name: str) -> str | None:
    """The op's group, or None for host-side events (Python frames, waits, the executor)."""
    if name.startswith("$") or "Execute" in name or "Await" in name or name.startswith(("end:", "Pjit")):
        return None
    if name.startswith(("ynn_fusion", "dot")):
        return "matmul (YNNPACK fusions, dots)"
    if name.split(".")[0] in ("copy", "wrapped_copy", "concatenate", "transpose", "copy_bitcast_fusion"):
        return "copies, transposes, concatenations"
    if "fusion" in name or name.startswith("wrapped_"):
        return "other fusions (elementwise)"
    return "other"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", default="lstm_ppo")
    ap.add_argument("--boats", type=int, default=1024)
    ap.add_argument("--scenario", default="paper_simple")
    ap.add_argument("--updates", type=int, default=3)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--peer", action="store_true", help="trace bench_peers.py's rejax side of --algo instead")
    args = ap.parse_args()
    if args.peer:
        sys.path.insert(0, os.path.dirname(__file__))
        import bench_peers

        side, _ = bench_peers.rejax_algo(args.algo, args.scenario, args.boats)
        units = side.units
    else:
        # The program `usv-jax bench train` times: one update per call of the preset at --boats.
        side, _, algo, _ = train_side(args.algo, args.boats, args.scenario, updates=1)
        units = algo.steps_per_update
    update = side.step
    state = jax.block_until_ready(update(side.state))
    t = time.perf_counter()
    for _ in range(args.updates):
        state = update(state)
    jax.block_until_ready(state)
    wall = (time.perf_counter() - t) / args.updates
    with tempfile.TemporaryDirectory() as d:
        with jax.profiler.trace(d, create_perfetto_trace=True):
            for _ in range(args.updates):
                state = update(state)
            jax.block_until_ready(state)
        total, count = self_times(d)
    info = machine.info()
    print(
        f"{'rejax ' if args.peer else ''}{args.algo}, {args.boats} boats, {args.scenario}; "
        f"jax {jax.__version__}, {info.get('cpu')}: {wall:.3f} s per call untraced ({units / wall:,.0f} env-steps/s)"
    )
    groups = collections.Counter()
    for name, us in total.items():
        if (g := group(name)) is not None:
            groups[g] += us
    op_time = sum(groups.values())
    for g, us in groups.most_common():
        print(f"{g:38s} {us / args.updates / 1e3:8.1f} ms per update  {us / op_time:6.1%} of op time")
    print("ops with the most self time (per update; xN: runs per update)")
    ranked = [(us, n) for n, us in total.items() if group(n) is not None]
    for us, name in sorted(ranked, reverse=True)[: args.top]:
        print(f"{us / args.updates / 1e3:8.1f} ms  x{count[name] / args.updates:5.0f}  {group(name)[:12]:12s}  {name}")


if __name__ == "__main__":
    main()
