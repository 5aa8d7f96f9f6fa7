#!/usr/bin/env python
"""Why a scripted COLREG pilot's encounters on the validation suites were not compliant:
its compliance per encounter type and the first failed check of each violation
(``evaluation.summarise``'s ``violations``), per suite.  Validation suites only.

    python experiments/colreg_violations.py                 # the tuned planner
    python experiments/colreg_violations.py --pilot colreg_pilot_rule17
    python experiments/colreg_violations.py --stand-on \
        --feasibility experiments/results/colreg/feasibility_colreg_converging_val.json \
        --json experiments/results/colreg/planner_stand_on.json

``--stand-on`` also lists every stand-on and overtaken encounter (``colreg_standon.py``'s
rows: entry, first heading drift past 5 deg, verdict) with the goal's bearing from own
ship's heading at entry and at the drift, and which way she drifted: whether the pilot
leaves its course by steering for an off-bow goal (its "no manoeuvre" is steering for the
goal) or by a manoeuvre.  Each suite's line also counts the episodes where own ship both
stands on for one target and must manoeuvre for another (``colreg_pilot_tune.conflicts``),
and how many of them were passed compliantly.

Result (2026-12-22, 2-core AMD EPYC, 5 min; the third tuning round's planner): of 48
violations, 23 + 11 stand-on and 13 overtaken ``course_not_held``, and one head-on
``port_swing``.  With ``--stand-on`` (2026-12-23, 5 min): every Rule 17 violation is a
starboard turn begun before the extremis range with the goal dead ahead at entry, at a
median 34.5 m (``colreg_converging_val``) and 41.6 m (``colreg_mixed_val``); of the 20
converging episodes with one, 4 (19, 28, 32, 36) are passed compliantly by some plan of
the feasibility search that turns once a target is in sight.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import colreg_pilot_tune  # noqa: E402
import colreg_standon  # noqa: E402
import colreg_study  # noqa: E402

from usv_jax import evaluation  # noqa: E402
from usv_jax.training.runs import read_json, write_json  # noqa: E402
from usv_jax.world import colreg  # noqa: E402


def goal_bearing_deg(episodes, env, j: int, t: int) -> float:
    """The goal's bearing from own ship's heading [deg, + = starboard] at step ``t`` of
    episode ``j`` (scenario ``j`` of the suite)."""
    x, y = np.asarray(episodes["track"], np.float64)[t, j]
    gx, gy = np.asarray(env.pool_goal, np.float64)[j]
    psi = float(np.asarray(episodes["traffic_psi"], np.float64)[t, j])
    return float(np.degrees(colreg.wrap(np.arctan2(gy - y, gx - x) - psi)))


def stand_on_rows(episodes, env) -> list[dict]:
    """``colreg_standon.encounters`` of every episode, with the goal's bearing at entry and
    at the drift [deg], and the drift's side (+1 starboard)."""
    rows = []
    psi = np.asarray(episodes["traffic_psi"], np.float64)
    for r in colreg_standon.encounters(episodes, env.colreg_params):
        j = r["episode"]
        r["goal_bearing_at_entry_deg"] = goal_bearing_deg(episodes, env, j, r["entry_step"])
        if r["drift_step"] is not None:
            t = r["drift_step"]
            r["goal_bearing_at_drift_deg"] = goal_bearing_deg(episodes, env, j, t)
            r["drift_side"] = int(np.sign(colreg.wrap(psi[t, j] - psi[r["entry_step"], j])))
        rows.append(r)
    return rows


def stand_on_summary(rows) -> dict:
    """The Rule 17 course violations among ``rows``: how many, the range at the drift [m]
    (10th, 50th, 90th percentiles), to which side, and how many began with the goal more
    than 2 deg off the bow."""
    bad = [r for r in rows if r["violation"] == "course_not_held"]
    if not bad:
        return {"course_not_held": 0}
    return {
        "course_not_held": len(bad),
        "drift_range_p10_p50_p90_m": [
            round(float(x), 1) for x in np.percentile([r["drift_range"] for r in bad], [10, 50, 90])
        ],
        "drift_to_starboard": sum(r["drift_side"] > 0 for r in bad),
        "goal_off_the_bow_at_entry": sum(abs(r["goal_bearing_at_entry_deg"]) > 2.0 for r in bad),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--pilot", default=colreg_study.PLANNER, help="a colreg_study scripted pilot (default: the planner)"
    )
    ap.add_argument("--episodes", type=int, default=50, help="scenarios per suite")
    ap.add_argument("--stand-on", action="store_true", help="list every stand-on and overtaken encounter")
    ap.add_argument(
        "--feasibility",
        default="",
        help="with --stand-on: an imazu_feasibility.py --suite JSON; counts the episodes whose Rule 17 breaks some "
        "plan of its search avoids (passed, every encounter compliant, turning once a target is in sight)",
    )
    ap.add_argument("--json", default="", help="write the figures (and with --stand-on the encounters) here")
    args = ap.parse_args()
    result = {"pilot": args.pilot, "suites": {}}
    feasibility = read_json(args.feasibility) if args.feasibility else None
    extra = colreg_study.HEADING_OBS if args.pilot == colreg_study.PLANNER else ()
    for suite in colreg_pilot_tune.SUITES:
        env, params = colreg_study.pilot_eval_env(suite, extra)
        pilot = colreg_study.scripted_pilot(args.pilot, env, params)
        (episodes,) = evaluation.evaluate_params(
            pilot, {"unused": jnp.zeros(1)}, env, params, args.episodes, record=args.stand_on
        )
        m = evaluation.summarise(episodes)
        shown = {k: round(v, 3) for k, v in m.items() if k.startswith("compliance")}
        violations = {k: v for k, v in m["violations"].items() if v}
        both = colreg_pilot_tune.conflicts(m["per_episode"])
        print(suite, json.dumps(shown), json.dumps(violations), "stand on and give way:", json.dumps(both), flush=True)
        result["suites"][suite] = {"compliance": shown, "violations": violations, "conflicts": both}
        if args.stand_on:
            rows = stand_on_rows(episodes, env)
            result["suites"][suite]["stand_on_encounters"] = rows
            for r in rows:
                print("  ", json.dumps({k: round(v, 1) if isinstance(v, float) else v for k, v in r.items()}))
            result["suites"][suite]["stand_on_summary"] = stand_on_summary(rows)
            print(suite, "Rule 17 course violations:", json.dumps(result["suites"][suite]["stand_on_summary"]))
            if feasibility is not None and feasibility["suite"] == suite:
                cases = feasibility["cases"]  # case i + 1 is episode i
                broken = sorted({r["episode"] for r in rows if r["violation"] == "course_not_held"})
                avoidable = [j for j in broken if cases[j]["plans_passed_and_compliant_turning_in_sight"] > 0]
                feasible = {
                    "episodes_breaking_rule_17": len(broken),
                    "of_them_with_a_compliant_plan_in_sight": avoidable,
                }
                result["suites"][suite]["feasibility"] = feasible
                print(suite, json.dumps(feasible))
    if args.json:
        write_json(args.json, result)


if __name__ == "__main__":
    main()
