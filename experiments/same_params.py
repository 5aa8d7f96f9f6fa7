#!/usr/bin/env python
"""Does a change keep what is learned?  A preset's train state after ``--updates``
updates, at two commits, leaf by leaf.

Each commit is checked out into a git worktree (:mod:`commits`); one process per commit
builds the preset at ``--boats`` with this checkout's harness (``usv_jax.bench.train_side``,
loaded by path, as ``bench_commits.py`` does), runs the updates from the same seed and
writes every floating-point leaf of the state (parameters, optimiser moments, running
statistics, the env state); then the leaves are compared: bit for bit, and the largest
relative difference |a - b| / (|a| + 1e-3).  A speed change that only moves work (such as
computing a fixed network's features once per rollout instead of once per minibatch)
should read "identical"; one that reorders float sums, a small difference.

    python experiments/same_params.py --commits 0123abc,HEAD --algo lstm_ppo --boats 128 --updates 2
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from commits import harness as load_harness  # noqa: E402
from commits import worktree  # noqa: E402


def worker(args):
    harness = load_harness()
    import jax
    import jax.numpy as jnp

    import usv_jax

    print(f"usv_jax from {os.path.dirname(usv_jax.__file__)}", flush=True)
    side, _, _, _ = harness.train_side(args.algo, args.boats, args.scenario, updates=1)
    state = side.state
    for _ in range(args.updates):
        state = side.step(state)
    leaves = [
        np.asarray(x) for x in jax.tree.leaves(state) if hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.floating)
    ]
    np.savez(args.out, *leaves)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--commits", required=True, help="two commits, comma-separated (HEAD: this checkout)")
    ap.add_argument("--algo", default="lstm_ppo")
    ap.add_argument("--boats", type=int, default=128)
    ap.add_argument("--scenario", default="paper_simple")
    ap.add_argument("--updates", type=int, default=2)
    ap.add_argument("--out", default=None, help=argparse.SUPPRESS)  # a worker's output file
    args = ap.parse_args()
    if args.out:
        return worker(args)
    commits = args.commits.split(",")
    if len(commits) != 2:
        ap.error(f"--commits={args.commits!r} is invalid: give exactly two commits")
    states = []
    with tempfile.TemporaryDirectory() as d:
        for i, commit in enumerate(commits):
            out = os.path.join(d, f"{i}.npz")
            cmd = [sys.executable, __file__, "--commits", args.commits, "--algo", args.algo, "--boats", str(args.boats)]
            cmd += ["--scenario", args.scenario, "--updates", str(args.updates), "--out", out]
            subprocess.run(cmd, check=True, env={**os.environ, "PYTHONPATH": worktree(commit)})
            with np.load(out) as f:
                states.append([f[k] for k in f.files])
    a, b = states
    if len(a) != len(b) or any(x.shape != y.shape for x, y in zip(a, b)):
        raise SystemExit(f"the states differ in structure: {len(a)} and {len(b)} floating-point leaves")
    same = all(np.array_equal(x, y) for x, y in zip(a, b))
    worst = max(float(np.max(np.abs(x - y) / (np.abs(x) + 1e-3), initial=0.0)) for x, y in zip(a, b))
    print(
        f"{args.algo}, {args.boats} boats, {args.updates} updates, {commits[0]} vs {commits[1]}: {len(a)} leaves, "
        + ("identical" if same else f"not identical, largest relative difference {worst:.3g}")
    )


if __name__ == "__main__":
    main()
