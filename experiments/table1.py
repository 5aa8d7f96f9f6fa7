#!/usr/bin/env python
"""The comparison study behind ``experiments/results/table1/``: ``usv-jax sweep`` with the
study's settings (``experiments/protocol.py``), 4 algorithms x 2 scenarios x 10 seeds.
Restartable: run the same command again after an interruption.

    python experiments/table1.py --out runs/table1
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import protocol  # noqa: E402

from usv_jax.sweep import sweep  # noqa: E402

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/table1")
    ap.add_argument("--scenarios", default="paper_simple,paper_complex", help="comma-separated; one at a time is fine")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    try:
        cfg = protocol.sweep_config(scenarios=tuple(s for s in args.scenarios.split(",") if s))
        sweep(cfg, args.out, verbose=not args.quiet)
    except ValueError as e:
        print(f"table1.py: error: {e}", file=sys.stderr)
        sys.exit(2)
