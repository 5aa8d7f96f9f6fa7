#!/usr/bin/env python
"""Where a trained run loses its stand-on encounters (Rule 17(a): keep course and speed).

For each STAND_ON or OVERTAKEN encounter of the run's first seed on a held-out suite: the
range and step at entry (the first step the target is classified at risk), the range and
step where own ship's heading first drifts more than ``stand_on_tolerance`` from her
heading at entry, the compliance verdict, and whether the target was still beyond the
lidar's ``max_range`` at that drift (then the policy could not have seen it).  The same
evaluator and checks as ``eval.json``.  ``--extremis-ranges`` judges the same tracks again
with other ranges at which Rule 17(b)'s action becomes due (the checks' ``extremis_range``,
25 m; MOOS-IvP's stand-on behaviour enters its in-extremis mode within 75 m when the
predicted CPA is under 10 m): whether a later threshold would make the policy's stand-on
manoeuvres compliant, or whether what it does after the threshold breaks the rules too.

    python experiments/colreg_standon.py runs/colreg/paper/ppo/... --suite colreg_crossing_val \
        [--extremis-ranges 50,75]
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json

import numpy as np

from usv_jax.evaluation import evaluate_params
from usv_jax.training import runs
from usv_jax.world import colreg


def encounters(episodes, rules: colreg.ColregParams):
    """One dict per stand-on or overtaken encounter of one seed's episode arrays."""
    out = []
    for j, n in enumerate(np.asarray(episodes["steps"]).astype(int)):
        n = max(n, 1)
        kinds = np.asarray(episodes["traffic_kinds"])[:n, j]
        ranges = np.asarray(episodes["traffic_ranges"], np.float64)[:n, j]
        psi = np.asarray(episodes["traffic_psi"], np.float64)[:n, j]
        speed = np.asarray(episodes["traffic_speed"], np.float64)[:n, j]
        for k in range(kinds.shape[1]):
            if not np.isfinite(ranges[:, k]).any():
                continue  # an empty target slot
            kind, start = colreg.encounter_entry(kinds[:, k])
            if colreg.ENCOUNTERS[kind] not in ("stand_on", "overtaken"):
                continue
            verdict = colreg.compliance(kind, psi, speed, ranges[:, k], start, rules)
            drift = np.abs(np.asarray(colreg.wrap(psi[start:] - psi[start])))
            off = np.flatnonzero(drift > rules.stand_on_tolerance)
            out.append(
                {
                    "episode": j,
                    "type": colreg.ENCOUNTERS[kind],
                    "entry_step": int(start),
                    "entry_range": float(ranges[start, k]),
                    "drift_step": int(start + off[0]) if off.size else None,
                    "drift_range": float(ranges[start + off[0], k]) if off.size else None,
                    "violation": verdict["violation"],
                }
            )
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--suite", required=True, help="held-out suite with traffic, e.g. colreg_crossing_val")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--extremis-ranges", default="", help="comma-separated extremis ranges [m] to judge again with")
    args = ap.parse_args()
    cfg, algo, state = runs.load_run(args.run_dir)
    env, params = cfg.env.make_eval(args.suite)
    episodes = evaluate_params(algo, algo.params_of(state), env, params, args.episodes)[0]
    rows = encounters(episodes, env.colreg_params)
    drifted = [r for r in rows if r["drift_range"] is not None]
    summary = {
        "suite": args.suite,
        "encounters": len(rows),
        "violations": dict(collections.Counter(r["violation"] or "compliant" for r in rows)),
        "entry_step_median": float(np.median([r["entry_step"] for r in rows])) if rows else None,
        "entry_range_median_m": float(np.median([r["entry_range"] for r in rows])) if rows else None,
        "drift_range_p10_p50_p90_m": np.percentile([r["drift_range"] for r in drifted], [10, 50, 90]).tolist()
        if drifted
        else None,
        "drift_beyond_lidar_share": float(np.mean([r["drift_range"] > env.lidar.max_range for r in drifted]))
        if drifted
        else None,
        "steps_entry_to_drift_median": float(np.median([r["drift_step"] - r["entry_step"] for r in drifted]))
        if drifted
        else None,
    }
    # How own ship's speed develops in these episodes (steps 0, 10, 20, 40, 80).
    speed = np.asarray(episodes["traffic_speed"], np.float64)  # [T, episodes], NaN after the end
    summary["speed_median_at_steps_0_10_20_40_80"] = [float(np.nanmedian(speed[t])) for t in (0, 10, 20, 40, 80)]
    # Whether own ship holds any heading at all: her heading change from step 0 in every
    # episode, whatever its encounters (a weave of the rudder breaks Rule 17's 5 deg at once).
    psi = np.asarray(episodes["traffic_psi"], np.float64)  # [T, episodes]
    turn = np.degrees(np.abs(np.asarray(colreg.wrap(psi - psi[:1]))))
    summary["heading_change_deg_median_at_steps_1_2_3_5_10"] = [float(np.nanmedian(turn[t])) for t in (1, 2, 3, 5, 10)]
    summary["episodes_past_5deg_by_step_3_share"] = float(np.mean(np.nanmax(turn[:4], axis=0) > 5.0))
    summary["violations_by_extremis_range_m"] = {
        r: dict(
            collections.Counter(
                e["violation"] or "compliant"
                for e in encounters(episodes, dataclasses.replace(env.colreg_params, extremis_range=float(r)))
            )
        )
        for r in [x for x in args.extremis_ranges.split(",") if x]
    }
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
