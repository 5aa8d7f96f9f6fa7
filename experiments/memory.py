#!/usr/bin/env python
"""Memory, tested where it should matter: LSTM-PPO vs MLP-PPO vs a 4-frame-stack MLP-PPO on
a partially observable variant of ``paper_simple``, designed before any result was seen.

The variant (``POMDP``), and why each part needs memory:

- an unobserved current, drawn per episode: uniform speed in 0.3-1.0 m/s, any direction
  (``env.random_current``).  The ego observation's velocities are through the water, so
  the set drift shows only in how the goal bearing and the lidar scene move over several
  steps; a policy that remembers can estimate it and crab against it;
- lidar blackouts: each step a blackout starts with probability 0.02 and lasts 10-30
  steps (5-15 s) during which every ray reads nothing (``env.lidar_blackout_rate``,
  ``env.lidar_blackout_steps``; about 29% of steps dark).  An obstacle seen before a
  blackout is remembered or forgotten.

Protocol: the study's (``protocol.py``: 2M env steps per seed, constant learning rates,
each algorithm with its tuned picks), 5 seeds per network, trained and evaluated on the
variant (the 50 test scenarios of ``paper_simple`` with the same current and blackouts;
their currents are a fixed function of each scenario's seed).  Every network got the same
tuning budget, the main tuning's (none on this variant): LSTM-PPO its own picks, the MLP
and the frame stack PPO's.  Results: ``experiments/results/memory/memory.{md,json}``.

    python experiments/memory.py --out runs/memory
"""

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import ablations  # noqa: E402
import protocol  # noqa: E402

from usv_jax.analysis import stats  # noqa: E402

POMDP = ("env.random_current=[0.3,1.0]", "env.lidar_blackout_rate=0.02", "env.lidar_blackout_steps=[10,30]")
SCENARIO = "paper_simple"
VARIANTS = [
    ("LSTM-PPO", "lstm_ppo", SCENARIO, POMDP),
    ("MLP-PPO", "ppo", SCENARIO, POMDP),
    ("4-frame MLP-PPO", "ppo", SCENARIO, (*POMDP, 'agent.network="stack"', "agent.frame_stack=4")),
]
RESULTS = os.path.join(os.path.dirname(__file__), "results", "memory")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--total-steps", type=float, default=protocol.TOTAL_STEPS)
    ap.add_argument("--out", default="runs/memory")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    rows = ablations.run("memory", VARIANTS, args, {})
    lstm = next(r for r in rows if r[0] == "LSTM-PPO")[4]
    lines = [
        "# Memory on a partially observable paper_simple",
        "",
        "Written by `python experiments/memory.py` (its docstring has the design, fixed before",
        f"any result): {args.seeds} seeds x {int(args.total_steps):,} env steps per network; held-out",
        "success, collision and path on the variant: IQM [95% stratified-bootstrap interval];",
        "P(LSTM > X): probability that an LSTM-PPO seed beats a seed of X on success.",
        "",
        "| network | success | collision | path [m] | P(LSTM > X) | per-seed success |",
        "|---|---|---|---|---|---|",
    ]
    out = {"variant": list(POMDP), "scenario": SCENARIO, "seeds": args.seeds, "total_steps": int(args.total_steps)}
    out["rows"] = []
    for label, _, _, c, per_seed in rows:
        p = (
            "-"
            if label == "LSTM-PPO"
            else ablations.fmt(stats.probability_of_improvement([lstm], [per_seed], reps=2000), ".2f")
        )
        lines.append(
            f"| {label} | {ablations.fmt(c['success_rate'], '.3f')} | {ablations.fmt(c['collision_rate'], '.3f')} | "
            f"{ablations.fmt(c['path_length_mean'], '.1f')} | {p} | " + ", ".join(f"{x:.2f}" for x in per_seed) + " |"
        )
        out["rows"].append(
            {
                "network": label,
                **{k: [float(x) for x in v] for k, v in c.items()},
                "per_seed_success": [float(x) for x in np.asarray(per_seed)],
            }
        )
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "memory.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(RESULTS, "memory.json"), "w") as f:
        json.dump(out, f, indent=1)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
