#!/usr/bin/env python
"""Weights of the COLREG reward terms, chosen on validation scenarios only.

Each configuration trains 2 seeds (100 and 101, apart from the study's 0-4) x 2M env
steps on ``colreg_mixed`` with the study's recipe for the algorithm (``protocol.py``:
constant learning rate, the tuned boats per seed) and ``env.ray_velocity=true``, and is
evaluated on the 50 validation scenarios ``colreg_mixed_val`` (never on a test suite,
never on ``imazu``).  The pick: the highest mean compliance rate among the configurations
whose validation success is at least ``MIN_SUCCESS``.  Results go to
``experiments/results/colreg/tuning.json``, which ``colreg_study.py`` reads.

History (the terms changed while this search ran; kept so that the pick can be judged):
the first COLREG reward penalised the yaw *rate* (port yaw rate in give-way, any yaw rate
standing on, weights 1.0 / 1.0 / 0.5); PPO and LSTM-PPO trained with it kept stand-on
compliance at 0.0 on the validation suite (every stand-on encounter: course not held),
so the terms were redefined on own heading against its value at each encounter's entry,
as the compliance checks judge it.  A stand-on term flat inside the 5 deg tolerance
(weights 0.5 / 0.5 / 0.5, then 1.0 / 2.0 / 0.5) still gave 0.0: PPO's drift sat at 6-10
deg, just beyond the band, so the term now grows from 0 deg.  Those runs are not
reproducible with the current code and are not in the table; the configurations below are.

    python experiments/colreg_tune.py --out runs/colreg_tune [--algos ppo,lstm_ppo]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import protocol  # noqa: E402

from usv_jax.sweep import run_dir, sweep  # noqa: E402
from usv_jax.training.runs import read_json, write_json  # noqa: E402

SCENARIO, SUITE = "colreg_mixed", "colreg_mixed_val"
SEEDS, SEED, TOTAL_STEPS = 2, 100, 2_000_000
MIN_SUCCESS = 0.85
TRAFFIC_ENV = ("env.ray_velocity=true",)
# name -> (colreg_port, colreg_stand_on, colreg_cpa)
WEIGHTS = {
    "p1_s2_c0.5": (1.0, 2.0, 0.5),
}
RESULTS = os.path.join(os.path.dirname(__file__), "results", "colreg")
KEPT = ("config.json", "summary.json", "eval.json")


def overrides(weights) -> tuple:
    port, stand_on, cpa = weights
    return (
        f"env.reward.colreg_port={port}",
        f"env.reward.colreg_stand_on={stand_on}",
        f"env.reward.colreg_cpa={cpa}",
    )


def train(args, algo: str, name: str) -> str:
    out = os.path.join(args.out, algo, name)
    cfg = protocol.sweep_config(
        algos=(algo,),
        scenarios=(SCENARIO,),
        seeds=SEEDS,
        total_steps=TOTAL_STEPS,
        seed=SEED,
        eval_every=0,
        overrides=protocol.study_overrides((algo,)) + TRAFFIC_ENV + overrides(WEIGHTS[name]) + (f"eval_suite={SUITE}",),
    )
    sweep(cfg, out, verbose=not args.quiet, report=False)
    return run_dir(out, SCENARIO, algo)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/colreg_tune")
    ap.add_argument("--algos", default="ppo,lstm_ppo")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    rows = []
    for algo in args.algos.split(","):
        for name, weights in WEIGHTS.items():
            dest = os.path.join(RESULTS, "tuning", algo, name)
            if not os.path.exists(os.path.join(dest, "eval.json")):
                src = train(args, algo, name)
                os.makedirs(dest, exist_ok=True)
                for f in KEPT:
                    shutil.copy2(os.path.join(src, f), os.path.join(dest, f))
            ev = read_json(os.path.join(dest, "eval.json"))
            rows.append(
                {
                    "algo": algo,
                    "name": name,
                    "weights": dict(zip(("colreg_port", "colreg_stand_on", "colreg_cpa"), weights)),
                    **{k: ev[k] for k in ("success_rate", "compliance_rate", "near_miss_rate", "collision_rate")},
                    **{k: ev[k] for k in ev if k.startswith("compliance_")},
                    "violations": ev.get("violations"),
                }
            )
            print(json.dumps(rows[-1]))
    ok = [r for r in rows if r["success_rate"] >= MIN_SUCCESS] or rows
    pick = max(ok, key=lambda r: (np.nan_to_num(r["compliance_rate"]), r["success_rate"]))
    write_json(
        os.path.join(RESULTS, "tuning.json"), {"suite": SUITE, "min_success": MIN_SUCCESS, "rows": rows, "pick": pick}
    )
    print("pick:", pick["name"], pick["weights"])


if __name__ == "__main__":
    main()
