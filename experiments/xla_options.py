#!/usr/bin/env python
"""Does an XLA:CPU compiler option speed up a training program?  One preset's training
updates (``usv_jax.bench.train_side``, paper_simple, with ``bench_peers.py``'s settings
for it) compiled once with the defaults and once per option set given, the programs timed
in alternating windows (``usv_jax.bench.timed_windows``), each reported as env-steps/s and as the median of its
paired ratios to the default's windows.  ``compiler_options`` apply to one compiled
program only, so a kept option would change our program and not a peer's in the same
process; options that change float results (fast math, another dot library) would also
change what is learned and need the learning tests.

    python experiments/xla_options.py --algo ppo --boats 256 \
        "{'xla_cpu_scheduler_type': 'CPU_SCHEDULER_TYPE_MEMORY_OPTIMIZED'}"
"""

from __future__ import annotations

import argparse
import ast
import os
import statistics
import sys
import time

import jax

sys.path.insert(0, os.path.dirname(__file__))
from bench_peers import ours_settings  # noqa: E402

from usv_jax import machine  # noqa: E402
from usv_jax.agents.common import run_updates  # noqa: E402
from usv_jax.bench import Side, timed_windows, train_side  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("options", nargs="+", help="a Python dict literal of compiler options per variant")
    ap.add_argument("--algo", default="ppo")
    ap.add_argument("--boats", type=int, default=256)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    sets, updates = ours_settings(args.algo)
    side, _, algo, _ = train_side(args.algo, args.boats, "paper_simple", updates, overrides=sets)
    program = jax.jit(lambda s: run_updates(algo, s, updates)[0])
    sides = {"default": side}
    for text in args.options:
        options = ast.literal_eval(text)
        t0 = time.perf_counter()
        compiled = program.lower(side.state).compile(compiler_options=options)
        print(f"{text}: compiled in {time.perf_counter() - t0:.1f} s", flush=True)
        sides[text] = Side(compiled, side.state, side.units)
    print(f"{args.algo} at {args.boats} boats; {machine.describe(machine.info())}")
    r = timed_windows(sides, args.seconds, args.repeats)
    base = r["default"]["rates"]
    for name, row in r.items():
        paired = [a / b for a, b in zip(row["rates"], base)]
        print(
            f"{name:<70} {row['median']:>9,.0f} [{row['min']:,.0f}-{row['max']:,.0f}]"
            f"  paired {statistics.median(paired):.3f} [{min(paired):.3f}-{max(paired):.3f}]"
        )


if __name__ == "__main__":
    main()
