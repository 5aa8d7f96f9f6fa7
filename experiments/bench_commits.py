#!/usr/bin/env python
"""Speed at several commits, side by side: the env step (``--what env``; e.g. before and
after target vessels were added, on scenarios without traffic), a preset's training
update (``--what train --algo lstm_ppo``; e.g. before and after a change to the LSTM) or
building an env again in the same process (``--what construct``: ``USVEnv(scenario,
pool_size=--pool-size)`` after a first one, as a notebook or a test session does).

Each commit is checked out into a git worktree (:mod:`commits`); for each scenario, one
process per commit times the work with this checkout's harness (``usv_jax.bench``, loaded
by path: ``env_side`` uses only the env's batch API, ``train_side`` only the config and
algorithm API) on that commit's code, in one window of at least ``--seconds``; the
commits alternate, ``--repeats`` rounds, and the median and range are reported.  Compile
time is apart (each process compiles before timing).

    python experiments/bench_commits.py --commits aa33be9,HEAD --scenarios paper_simple,paper_complex
    python experiments/bench_commits.py --what train --algo lstm_ppo --boats 1024 --commits 25a6950,HEAD \
        --scenarios paper_simple
    python experiments/bench_commits.py --what construct --commits 74c0bf8,HEAD --scenarios open_water,paper_simple
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

sys.path.insert(0, os.path.dirname(__file__))
from commits import harness as load_harness  # noqa: E402
from commits import worktree  # noqa: E402


def worker(args):
    # This checkout's harness, loaded by path; the env from whichever usv_jax is on PYTHONPATH.
    harness = load_harness()
    import usv_jax

    if args.what == "env":
        from usv_jax.env import USVEnv

        env = USVEnv(args.scenarios, pool_size=64)
        side = harness.env_side(env, env.default_params, args.boats, args.steps)
    elif args.what == "construct":
        import jax

        from usv_jax.env import USVEnv

        def build(calls):
            env = USVEnv(args.scenarios, pool_size=args.pool_size)
            jax.block_until_ready(env.pool_reading)  # the constructor's last device work
            return calls + 1

        side = harness.Side(build, build(0), 1.0)  # the first env (its compiles) is not timed
    else:
        side = harness.train_side(args.algo, args.boats, args.scenarios, args.updates)[0]
    r = harness.timed_windows({"side": side}, args.seconds, 1)["side"]  # the env step or a training update
    print(json.dumps({"rate": r["median"], "compile_s": side.compile_s, "usv_jax": usv_jax.__file__}))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--what", choices=("env", "train", "construct"), default="env")
    ap.add_argument("--pool-size", type=int, default=64, help="scenario pool of each env built (--what construct)")
    ap.add_argument("--algo", default="lstm_ppo", help="preset timed with --what train")
    ap.add_argument("--updates", type=int, default=1, help="training updates per jitted call (--what train)")
    ap.add_argument("--commits", default="aa33be9,HEAD")
    ap.add_argument("--scenarios", default="paper_simple,paper_complex")
    ap.add_argument("--boats", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=50, help="env steps per jitted call")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    from usv_jax import machine

    m = machine.info()
    commits = args.commits.split(",")
    trees = {c: worktree(c) for c in commits}
    what = {
        "env": f"env step, boat-steps/s, {args.boats} boats",
        "train": f"{args.algo} training, env-steps/s, {args.boats} boats",
        "construct": f"envs built per second (after the first), pool of {args.pool_size}",
    }[args.what]
    print(
        f"{what}: median [min-max] of {args.repeats} alternating windows of "
        f">= {args.seconds:g} s; {machine.describe(m)}"
    )
    digits = 2 if args.what == "construct" else 0  # a few envs per second, or thousands of steps
    rows = []
    for scenario in args.scenarios.split(","):
        rates = {c: [] for c in commits}
        for _ in range(args.repeats):
            for c in commits:
                p = subprocess.run(
                    [
                        sys.executable,
                        __file__,
                        "--worker",
                        "--scenarios",
                        scenario,
                        "--boats",
                        str(args.boats),
                        "--steps",
                        str(args.steps),
                        "--seconds",
                        str(args.seconds),
                        "--what",
                        args.what,
                        "--algo",
                        args.algo,
                        "--updates",
                        str(args.updates),
                        "--pool-size",
                        str(args.pool_size),
                    ],
                    env=dict(os.environ, PYTHONPATH=trees[c]),
                    cwd=trees[c],
                    capture_output=True,
                    text=True,
                    check=True,
                )
                out = json.loads(p.stdout.strip().splitlines()[-1])
                assert out["usv_jax"].startswith(trees[c]), out["usv_jax"]
                rates[c].append(out["rate"])
        for c in commits:
            row = {"scenario": scenario, "commit": c, "rates": rates[c], "median": statistics.median(rates[c])}
            rows.append(row)
            lo, hi = min(rates[c]), max(rates[c])
            print(f"{scenario:>14} {c:>9}: {row['median']:>10,.{digits}f} [{lo:,.{digits}f}-{hi:,.{digits}f}]")
        base = statistics.median(rates[commits[0]])
        for c in commits[1:]:
            print(f"{scenario:>14} {c} / {commits[0]}: {statistics.median(rates[c]) / base:.3f}")
    if args.json:
        with open(args.json, "w") as f:
            result = {"benchmark": f"{args.what}_commits", "algo": args.algo, "boats": args.boats, "machine": m}
            json.dump({**result, "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
