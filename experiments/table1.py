#!/usr/bin/env python
"""The comparison study behind ``experiments/results/table1/``: the same as
``usv-jax sweep`` with the flags below (run ``python experiments/table1.py --help``).

    python experiments/table1.py --out runs/table1
    cp runs/table1/table1.* runs/table1/fig*.png experiments/results/table1/
"""

import argparse
import sys

from usv_jax.cli import add_sweep_arguments, sweep_config
from usv_jax.training.sweep import sweep

if __name__ == "__main__":
    args = add_sweep_arguments(argparse.ArgumentParser(description=__doc__.splitlines()[0]),
                               out_default="runs/table1").parse_args()
    try:
        sweep(sweep_config(args), args.out, verbose=not args.quiet, bootstrap_reps=args.bootstrap_reps)
    except ValueError as e:
        print(f"table1.py: error: {e}", file=sys.stderr)
        sys.exit(2)
