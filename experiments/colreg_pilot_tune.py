#!/usr/bin/env python
"""The scripted COLREG pilot's options, chosen on the validation suites alone.

Every variant of :class:`usv_jax.agents.colreg_pilot.ColregPilot` in :data:`VARIANTS` (its
default, and ``rule17_first`` with a grid of deadlines) sails ``colreg_converging_val``
and ``colreg_mixed_val`` (50 scenarios each) with the traffic study's observation
(``colreg_study.pilot_eval_env``) and is judged by the evaluator's checks.  The pick: the
variant with the most episodes passed and compliant over both suites, among those whose
success is at least ``--min-success`` on both (a teacher that collides teaches
collisions).  ``colreg_pilot_rule17`` in ``usv_jax.agents.colreg_pilot.PILOTS`` is that
pick.  No test suite is sailed here.  ``--steering course`` sails them with the env's
course autopilot (``USVEnv(steering="course")``: the pilot's action is then the set course,
held by the env's autopilot with the same gains); ``--only 0,2`` sails some variants only.

    python experiments/colreg_pilot_tune.py --json experiments/results/colreg/pilot_tuning.json
    python experiments/colreg_pilot_tune.py --steering course --only 0 \
        --json experiments/results/colreg/pilot_tuning_course.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(__file__))
import colreg_study  # noqa: E402

from usv_jax import evaluation  # noqa: E402
from usv_jax.agents.colreg_pilot import ColregPilot  # noqa: E402
from usv_jax.training.runs import write_json  # noqa: E402

SUITES = ("colreg_converging_val", "colreg_mixed_val")
METRICS = ("success_rate", "passed_rate", "compliance_rate", "compliance_stand_on")
VARIANTS = [
    {},
    {"extremis_speeds": (1.0, 0.5, 0.0)},
    {"rule17_first": True},
    {"rule17_first": True, "extremis_speeds": (1.0, 0.5, 0.0)},
    *(
        {"rule17_first": True, "deadline_m": d, "give_way_deadline_m": g}
        for d, g in ((20.0, 20.0), (30.0, 30.0), (35.0, 35.0), (20.0, 35.0), (20.0, 45.0), (25.0, 35.0), (25.0, 45.0))
    ),
]


def sail_variants(make_pilot, variants, envs, episodes: int = 50) -> list:
    """One row per options dict of ``variants``: :data:`METRICS` and the episodes passed and
    compliant on each suite of ``envs`` (suite -> (env, params), ``episodes`` scenarios
    each) of the pilot ``make_pilot(env, params, **options)``, and their sum over the
    suites; each row printed as it comes, with its seconds."""
    rows = []
    for options in variants:
        row = {"options": options, "passed_and_compliant": 0}
        t0 = time.perf_counter()
        for suite, (env, params) in envs.items():
            pilot = make_pilot(env, params, **options)
            (episodes_,) = evaluation.evaluate_params(pilot, {"unused": jnp.zeros(1)}, env, params, episodes)
            m = evaluation.summarise(episodes_)
            row[suite] = {k: m[k] for k in METRICS} | {"passed_and_compliant": m["passed_and_compliant"]}
            row["passed_and_compliant"] += m["passed_and_compliant"]
        rows.append(row)
        cells = " | ".join(
            f"{row[s]['success_rate']:.2f} {row[s]['passed_rate']:.2f} {row[s]['compliance_rate']:.3f} "
            f"{row[s]['compliance_stand_on']:.3f} {row[s]['passed_and_compliant']}"
            for s in envs
        )
        print(
            f"{json.dumps(options)} | {cells} | {row['passed_and_compliant']} ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    return rows


def best_eligible(rows, suites, min_success: float):
    """The pick rule: the row of :func:`sail_variants` with the most episodes passed and
    compliant over ``suites``, among those whose success is at least ``min_success`` on
    every one (the first of equals); None if no row is eligible."""
    eligible = [r for r in rows if all(r[s]["success_rate"] >= min_success for s in suites)]
    return max(eligible, key=lambda r: r["passed_and_compliant"]) if eligible else None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--min-success", type=float, default=0.9)
    ap.add_argument("--steering", default="rudder", help="USVEnv.steering of the suites")
    ap.add_argument("--only", default=None, help="comma-separated indices into VARIANTS")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    envs = {suite: colreg_study.pilot_eval_env(suite, (f"env.steering={args.steering}",)) for suite in SUITES}
    variants = VARIANTS if args.only is None else [VARIANTS[int(i)] for i in args.only.split(",")]
    rows = sail_variants(ColregPilot.for_env, variants, envs)
    pick = best_eligible(rows, SUITES, args.min_success)
    print("columns per suite: success, passed, compliance, stand-on compliance, passed and compliant")
    print(f"pick (success >= {args.min_success} on both): {json.dumps(pick['options'])}")
    if args.json:
        write_json(
            args.json, {"suites": SUITES, "steering": args.steering, "rows": rows, "pick": pick, "jax": jax.__version__}
        )


if __name__ == "__main__":
    main()
