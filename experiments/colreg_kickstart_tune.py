#!/usr/bin/env python
"""Kickstarted LSTM-PPO on the validation suite: how the imitation weight should fall.

Trains the traffic study's ``colreg_kickstart`` piece for LSTM-PPO (``colreg_study.py``:
the study's overrides, the COLREG reward terms and ``agent.teacher=colreg_pilot``) with
2 validation seeds (100 and 101, vmapped) and each ``agent.teacher_anneal`` of
``--anneals``, and evaluates each on ``colreg_mixed_val`` (never on a test suite).  The
weight starts at ``teacher_coef`` (1) and falls linearly to 0 at ``teacher_anneal`` of the
run: 0.5 is the default the study's first kickstart piece used; 100 holds it (it falls by
1% over the run).

Result (2026-12-21, 2-core AMD EPYC, 7 min per value; the eval.json files are in
``results/colreg/tuning_kickstart/``), ``colreg_mixed_val``: 0.5: success 0.85, near miss
0.33, compliance 0.520 (head-on 0.75, give-way 0.75, stand-on 0.0); 100: success 0.94,
near miss 0.09, compliance 0.635 (head-on, give-way and overtaking 1.0, stand-on 0.0).
The held weight is the study's ``colreg_kickstart_held``.

    python experiments/colreg_kickstart_tune.py --out runs/kick_val
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(__file__))
import colreg_study  # noqa: E402
import protocol  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/kick_val")
    ap.add_argument("--anneals", default="0.5,100", help="comma-separated teacher_anneal values")
    args = ap.parse_args()
    algo = "lstm_ppo"
    # The overrides the study's sweep gives this algorithm (its "lstm_ppo:agent.x=y" items resolved).
    study = protocol.study_overrides((algo,)) + colreg_study.TRAFFIC_ENV + colreg_study.REWARDS["colreg_kickstart"]
    sets = protocol.sweep_config(algos=(algo,), overrides=study).overrides_for(algo)
    for anneal in args.anneals.split(","):
        cmd = [
            *(sys.executable, "-m", "usv_jax.cli", "train", "--algo", algo, "--scenario", colreg_study.SCENARIO),
            *("--seeds", "2", "--seed", "100", "--total-steps", str(protocol.TOTAL_STEPS), "--eval-every", "0"),
            *("--eval-suite", "colreg_mixed_val", "--out", os.path.join(args.out, f"anneal_{anneal}")),
            *("--set", *sets, f"agent.teacher_anneal={anneal}"),
        ]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)


if __name__ == "__main__":
    main()
