#!/usr/bin/env python
"""Ablations of the Table-1 protocol (fewer seeds): each is a sweep of one algorithm with
overrides, in its own directory, then one table of held-out success, collision and path
(IQM over seeds with 95% stratified-bootstrap intervals) in ``OUT/ablations.md``.

- memory: LSTM vs MLP vs a 4-frame-stacked MLP, on paper_complex with 30% lidar dropout
  (where memory should matter);
- curiosity: LSTM-PPO with RND (the preset) and without;
- reward: the progress-shaped distance term (default) vs the paper's literal 1/d;
- density: LSTM-PPO trained and evaluated at low, medium and high random obstacle density.

    python experiments/ablations.py --seeds 3 --out runs/ablations [--only memory,curiosity]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import protocol  # noqa: E402

from usv_jax.analysis import stats  # noqa: E402
from usv_jax.analysis.study import load_sweep, per_seed_values  # noqa: E402
from usv_jax.sweep import sweep  # noqa: E402

DROPOUT = "env.lidar_dropout=0.3"
ABLATIONS = {  # name -> [(label, algo, scenario, extra overrides)]
    "memory": [
        ("LSTM-PPO", "lstm_ppo", "paper_complex", (DROPOUT,)),
        ("MLP-PPO", "ppo", "paper_complex", (DROPOUT,)),
        ("4-frame MLP-PPO", "ppo", "paper_complex", (DROPOUT, 'agent.network="stack"', "agent.frame_stack=4")),
    ],
    "curiosity": [
        ("LSTM-PPO + RND", "lstm_ppo", "paper_simple", ()),
        ("LSTM-PPO, no RND", "lstm_ppo", "paper_simple", ("agent.use_rnd=false",)),
    ],
    "reward": [
        ("progress d(t-1) - d(t)", "lstm_ppo", "paper_simple", ()),
        ("literal 1 / d(t)", "lstm_ppo", "paper_simple", ('env.distance_mode="inverse"',)),
    ],
    "density": [(f"density {d}", "lstm_ppo", f"random_{d}", ()) for d in ("low", "medium", "high")],
}


def run(name, variants, args, done):
    """``done`` maps (algo, scenario, overrides) to the directory that already trained it, so a
    variant shared by two ablations (the default LSTM-PPO on paper_simple) trains once."""
    rows = []
    for i, (label, algo, scenario, extra) in enumerate(variants):
        out = done.setdefault((algo, scenario, extra), os.path.join(args.out, name, f"{i}_{algo}"))
        cfg = protocol.sweep_config(
            algos=(algo,),
            scenarios=(scenario,),
            seeds=args.seeds,
            total_steps=int(args.total_steps),
            overrides=protocol.study_overrides((algo,)) + tuple(extra),
        )
        sweep(cfg, out, verbose=not args.quiet, report=False)
        _, runs = load_sweep(out)
        v = per_seed_values(runs[(scenario, algo)])
        cells = {}
        for key in ("success_rate", "collision_rate", "path_length_mean"):
            cells[key] = stats.stratified_bootstrap(v[key], stats.iqm, reps=2000)
        rows.append((label, scenario, args.seeds, cells, v["success_rate"]))
    return rows


def fmt(c, spec):
    p, lo, hi = c
    return "n/a" if not np.isfinite(p) else f"{p:{spec}} [{lo:{spec}}, {hi:{spec}}]"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--total-steps", type=float, default=protocol.TOTAL_STEPS)
    ap.add_argument("--only", default=",".join(ABLATIONS))
    ap.add_argument("--out", default="runs/ablations")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    lines = [
        "# Ablations",
        "",
        f"{args.seeds} seeds x {int(args.total_steps):,} env steps per seed, the Table-1 "
        "settings otherwise; held-out success, collision and path: IQM [95% stratified-bootstrap interval].",
        "",
    ]
    done = {}
    for name in args.only.split(","):
        lines += [
            f"## {name}",
            "",
            "| variant | scenario | seeds | success | collision | path [m] | per-seed success |",
            "|---|---|---|---|---|---|---|",
        ]
        for label, scenario, seeds, c, per_seed in run(name, ABLATIONS[name], args, done):
            lines.append(
                f"| {label} | {scenario} | {seeds} | {fmt(c['success_rate'], '.3f')} | "
                f"{fmt(c['collision_rate'], '.3f')} | {fmt(c['path_length_mean'], '.1f')} | "
                + ", ".join(f"{x:.2f}" for x in per_seed)
                + " |"
            )
        lines.append("")
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "ablations.md"), "w") as f:
            f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
