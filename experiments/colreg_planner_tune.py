#!/usr/bin/env python
"""The planning COLREG pilot's margin, chosen on the validation suites alone.

Every variant of :class:`usv_jax.agents.colreg_planner.ColregPlanner` in :data:`VARIANTS`
sails ``colreg_converging_val`` and ``colreg_mixed_val`` (50 scenarios each) with the
traffic study's observation and the ``"ais_encounter_heading"`` target list
(``colreg_study.pilot_eval_env``), judged by the evaluator's checks.  The variants (the second
round): the default (a target predicted within 10 m, the near-miss distance, counts as
passed unsafe, twice as bad as a broken rule; the metres short of 15 m rank below a broken
rule; ``defer_breaking``); the same without ``defer_breaking``; unsafe within 15 m (the
first round's pick); unsafe within 12 m.  The first round (at commit 330524f, before the
planner's tracks ended at the goal, its seek tables covered goals abaft the beam, it
manoeuvred only when that was predicted cleaner than steering for the goal, the extremis
crossing was interpolated, breaking a rule was deferred and the first waits were 1 s
apart; ``results/colreg/planner_tuning_round1.json``) picked unsafe within 15 m at 44 of
100.  Second round, 2026-12-22, 2-core AMD EPYC: 55, 52, 45, 52: the default is the pick.
The pick rule, fixed
before any variant was sailed, is ``colreg_pilot_tune.py``'s: the most episodes passed and
compliant over both suites, among the variants whose success is at least
``--min-success`` on both.  No test suite is sailed here.  Variants from index ``TUNED``
on are probes, sailed only when ``--only`` names them: 4, the pick planning afresh every
step (``commit=False``, a candidate DAgger expert), gave 50 (success 0.62 and 0.74;
2026-12-22, ``results/colreg/planner_receding.json``).  Third round (``--round 3``,
2026-12-22, 2-core AMD EPYC, 30 min): the second round's pick 55 (its stored row), with
tables from the present state 59 (``colreg_mixed_val`` 25 -> 29, ``colreg_converging_val``
30 as before), with the damp-first plans too 59 (the committing planner never picks them),
re-planned every step 48 (success 0.82 / 0.78): the pick is tables from the present state.

    python experiments/colreg_planner_tune.py --json experiments/results/colreg/planner_tuning.json
    python experiments/colreg_planner_tune.py --only 0 --env target_range=200 \
        --json experiments/results/colreg/planner_target_range_200.json
    python experiments/colreg_planner_tune.py --only 4 --json experiments/results/colreg/planner_receding.json
    python experiments/colreg_planner_tune.py --round 3 --json experiments/results/colreg/planner_tuning_round3.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import jax

sys.path.insert(0, os.path.dirname(__file__))
import colreg_pilot_tune  # noqa: E402
import colreg_study  # noqa: E402

from usv_jax.agents.colreg_planner import ColregPlanner  # noqa: E402
from usv_jax.training.runs import read_json, write_json  # noqa: E402

SUITES = colreg_pilot_tune.SUITES
VARIANTS = [
    {"margin_m": 5.0, "hard_margin_m": 0.0, "unsafe_weight": 2.0},
    {"margin_m": 5.0, "hard_margin_m": 0.0, "unsafe_weight": 2.0, "defer_breaking": False},
    {"margin_m": 5.0, "hard_margin_m": 5.0, "unsafe_weight": 2.0},
    {"margin_m": 5.0, "hard_margin_m": 2.0, "unsafe_weight": 2.0},
    # (Variants from index TUNED on are probes, run with --only, never part of the pick.)
    # The pick re-planning every step (a receding horizon; a candidate DAgger expert, its
    # action a function of the observation): run apart, --only 4, not part of the pick.
    {"margin_m": 5.0, "hard_margin_m": 0.0, "unsafe_weight": 2.0, "commit": False},
]

TUNED = 4  # the variants the pick is chosen among (the default run)

# Third round (``--round 3``, into ``results/colreg/planner_tuning_round3.json``): the
# second round's pick against the same with response tables from the present state
# (``from_present_state``), with the damp-first plans too (``damp_first``), and those
# re-planned every step (``commit=False``).  The second round's pick is not sailed again:
# its row is read from ``planner_tuning.json`` (the planner is deterministic and its
# default path unchanged by those options).  Same pick rule, fixed before the round ran.
PICK_2 = VARIANTS[0]
ROUND_3 = [
    {**PICK_2, "from_present_state": True},
    {**PICK_2, "from_present_state": True, "damp_first": True},
    {**PICK_2, "from_present_state": True, "damp_first": True, "commit": False},
]
# Fourth round (``--round 4``, into ``results/colreg/planner_tuning_round4.json``): every
# violation of the third round's pick on the validation suites but one is a stand-on or
# overtaken course not held (23 + 24 of 48), so the weight of a stand-on target passed
# unsafe against a broken rule (2 in the pick, twice a broken rule): 1 and 0.5, and 1 with
# the damp-first plans.  The third round's pick is its stored row; the same pick rule.
# Result (2026-12-22, 2-core AMD EPYC, 21 min): 59, 59, 59 with every compliance figure as
# the pick's, success on colreg_converging_val 0.86, 0.84, 0.86: the pick stays.
PICK_3 = ROUND_3[0]
ROUND_4 = [
    {**PICK_3, "stand_on_unsafe_weight": 1.0},
    {**PICK_3, "stand_on_unsafe_weight": 0.5},
    {**PICK_3, "stand_on_unsafe_weight": 1.0, "damp_first": True},
]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--min-success", type=float, default=0.9)
    ap.add_argument("--only", default=None, help="comma-separated indices into VARIANTS")
    ap.add_argument("--episodes", type=int, default=50, help="scenarios per suite")
    ap.add_argument(
        "--env", default="", help="comma-separated env overrides (x=y) of every suite, e.g. target_range=200"
    )
    ap.add_argument("--round", type=int, default=2, choices=(2, 3, 4), help="the round of variants (module docstring)")
    ap.add_argument(
        "--current-pick",
        action="store_true",
        help="sail the latest round's pick alone (colreg_study.PLANNER_PICK), e.g. with --env steering=course",
    )
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    extra = (*colreg_study.HEADING_OBS, *(f"env.{o}" for o in args.env.split(",") if o))
    envs = {suite: colreg_study.pilot_eval_env(suite, extra) for suite in SUITES}
    if args.current_pick:
        rows = colreg_pilot_tune.sail_variants(
            ColregPlanner.for_env, [colreg_study.PLANNER_PICK["options"]], envs, args.episodes
        )
    elif args.round in (3, 4):
        pick, variants = {3: (PICK_2, ROUND_3), 4: (PICK_3, ROUND_4)}[args.round]
        prior = [r for r in read_json(colreg_study.PLANNER_ROUNDS[args.round - 1])["rows"] if r["options"] == pick]
        rows = prior + colreg_pilot_tune.sail_variants(ColregPlanner.for_env, variants, envs, args.episodes)
    else:
        variants = VARIANTS[:TUNED] if args.only is None else [VARIANTS[int(i)] for i in args.only.split(",")]
        rows = colreg_pilot_tune.sail_variants(ColregPlanner.for_env, variants, envs, args.episodes)
    print("columns per suite: success, passed, compliance, stand-on compliance, passed and compliant")
    pick = colreg_pilot_tune.best_eligible(rows, SUITES, args.min_success)
    print(f"pick (success >= {args.min_success} on both): {json.dumps(pick and pick['options'])}")
    if args.json:
        write_json(args.json, {"suites": SUITES, "env": extra, "rows": rows, "pick": pick, "jax": jax.__version__})


if __name__ == "__main__":
    main()
