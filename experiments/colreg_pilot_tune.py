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
    python experiments/colreg_pilot_tune.py --round 2 --json experiments/results/colreg/pilot_tuning_round2.json

The second round (2026-12-24, 2-core AMD EPYC, 3 min): a wider pass (``clear_m`` 35 and 45
against 25) loses episodes (48 and 42 of 100, stand-on compliance on ``colreg_mixed_val``
0.14 and 0.17 against 0.22), a larger least turn (``min_turn_deg`` 30 and 40 against 20)
changes nothing (51): the pick stays ``colreg_pilot_rule17``.  The third round (``--round 3
--json experiments/results/colreg/pilot_tuning_round3.json``, 2 min; of the pick's 36 stand-on
encounters on ``colreg_converging_val``, 13 are "course not held" and 14 "unsafe",
``colreg_violations.py --pilot colreg_pilot_rule17 --stand-on``): slowing or stopping in
extremis, no port-ward course there or 20 deg of it, 48-51 (the eligible best, with the
speeds 0.5 and 0 added, ties the pick at 51 with the same stand-on compliance, 0.222 and
0.217, so the pick is kept); acting from 27.5 or 30 m, 48 and 39 (stand-on 0.08 from 30 m:
the course is left before 25 m); from 22.5 or 20 m, 49 and 46 (stand-on 0.19 and 0.14:
later is less safe).  Rule 17(b)'s action is not where this pilot loses.  The fourth round
(``--round 4 --env env.target_range=200 --json
experiments/results/colreg/pilot_tuning_round4.json``, 1.3 min): foresight does not help
either.  The pick itself with the longer list: 51 (27 + 24; success 0.92 / 0.88, one
episode less on each than with the 120 m list); classifying out to 140, 160 or 200 m
(``anticipate_m``): 51 each (26 + 25; success 0.88-0.90 / 0.84-0.88, stand-on compliance
0.22 / 0.19-0.23).  The late-entry drifts it was meant for stay (``colreg_converging_val``
episodes 19, 21 and 36 still leave the course 1-3 steps after entry): they begin while the
pilot turns for an off-bow goal at the start, and the risk only appears with that turn.
The fifth round (``--round 5 --json experiments/results/colreg/pilot_tuning_round5.json``,
2026-12-25, 2-core AMD EPYC, 1.4 min): ``colreg_pilot_rule17_late`` with the deadline for
any target at risk at 20 (itself), 17.5, 15 and 12.5 m: 54 each (28 + 26; success 0.94-0.96 /
0.84, stand-on compliance 0.25-0.28 / 0.35), so the validation suites do not tell these
apart and none is eligible by the success rule.
The sixth round (``--round 6 --json experiments/results/colreg/pilot_tuning_round6.json``,
2026-12-25, 2-core AMD EPYC, 2.5 min): the stand-on hold with the yaw damped 2, 4 or 8 times
(``hold_damping``): ``colreg_pilot_rule17`` 51 each (no change); ``colreg_pilot_rule17_late``
54, 54, 55, 55 (one more on ``colreg_mixed_val``, its stand-on compliance 0.39 against
0.35; success 0.96 / 0.84-0.86).  The late-entry drifts stay: they leave the course one step
after entry, faster than any rudder stops the turn.  The late pilot damped 4 times is
``colreg_pilot_rule17_late_damped``, a teacher to try (``colreg_kickstart_tune.py``).
The seventh round (``--round 7 --json experiments/results/colreg/pilot_tuning_round7.json``,
3 min): turning for the goal gently (``seek_limit_deg`` 5, 10, 20) so that an entry finds
less yaw: 47-48 (rule17) and 49-52 (late) of 100, success down to 0.78-0.88: rejected.
The eighth round (``--round 8 --json experiments/results/colreg/pilot_tuning_round8.json``,
2 min): seeking the goal only on courses that pass every target ahead 25 m off
(``seek_clear``): ``colreg_pilot_rule17`` 51 -> 53 (success 0.90 / 0.90: the eligible pick
of this round), damped as well 53; ``colreg_pilot_rule17_late`` 54 -> 56 (28 + 28, stand-on
compliance on ``colreg_mixed_val`` 0.38 against 0.35; success 0.96 / 0.86), damped as well
56: the most of any pilot variant.  The gain is on ``colreg_mixed_val`` alone; the late one
with it is ``colreg_pilot_rule17_late_clear``, a teacher to try.
Each row now also counts the conflict episodes (own ship stands on for one target while
another asks her to give way, :func:`conflicts`: 14 of ``colreg_converging_val`` and 30 of
``colreg_mixed_val``) passed and compliant.  The ninth round (``--round 9 --json
experiments/results/colreg/pilot_tuning_round9.json``, 2026-12-25, 2-core AMD EPYC, 1.6 min):
``colreg_pilot_rule17_late_clear`` 56 (11 of the 44 conflicts); both deadlines at 17.5, 15 or
12.5 m: 57 each (12; success 0.92-0.94 / 0.82-0.86); the give-way deadline at 25 or 30 m: 54
(9).  The tenth (``--round 10``, 2 min): a nearer CPA for the emergency that ends the hold
(``emergency_m`` 20, 15, 12.5) changes nothing (56 and 57 as without): the targets that end
it would pass under the safe distance (7 m in ``colreg_converging_val`` episode 0).  The
eleventh (``--round 11 --json experiments/results/colreg/pilot_tuning_round11.json``, 1 min):
holding at the band's slowest speed while a target at risk asks for a give-way turn
(``hold_slow``): 57 (12), with both deadlines at 17.5 m 58 (30 + 28; 13 of the conflicts,
stand-on compliance 0.33 / 0.33; success 0.94 / 0.84): ``colreg_pilot_rule17_late_slow``, a
teacher to try; none is eligible by the success rule.  The twelfth (``--round 12 --json
experiments/results/colreg/pilot_tuning_round12.json``, 1.3 min): the hold passing widest the
targets that ask for a give-way turn (``hold_for_give_way``) instead of every target ahead:
57 and 58, no change, because the candidate courses are 5 deg apart from the heading and the
band of 4 deg about the origin holds one or two of them (the hold chose mostly a speed).
The thirteenth (``--round 13 --json experiments/results/colreg/pilot_tuning_round13.json``,
2.5 min): 5 or 9 more courses spanning the band (``band_courses``): the clear pilot 56
either way, its success up from 0.96 / 0.86 to 0.98 / 0.94-0.96 (the eligible pick of the
round: the slow pilot with 9, 57); the slow pilot with them and ``hold_for_give_way`` 60
(31 + 29; 14 of the 44 conflicts; success 0.96 / 0.88; stand-on compliance 0.36 / 0.36),
with 5 or 9 alike, the most of any pilot variant: ``colreg_pilot_rule17_late_band`` (with 5),
a teacher to try.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import colreg_study  # noqa: E402

from usv_jax import evaluation  # noqa: E402
from usv_jax.agents.colreg_pilot import PILOTS, ColregPilot  # noqa: E402
from usv_jax.training.runs import write_json  # noqa: E402
from usv_jax.world import colreg  # noqa: E402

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
# The second round, around the first round's pick (``colreg_pilot_rule17``): how wide the
# pilot passes (``clear_m``) and how far it turns at least (``min_turn_deg``) when it gives
# way.  Rule 16 asks for "early and substantial action"; in a multi-ship encounter a wider
# give-way turn may leave a target that appears later (the list starts at 120 m) off its
# collision course, so that no stand-on encounter forms with it.
RULE17 = PILOTS["colreg_pilot_rule17"]
ROUNDS = {
    "1": VARIANTS,
    "2": [RULE17 | {"clear_m": c, "min_turn_deg": t} for c in (25.0, 35.0, 45.0) for t in (20.0, 30.0, 40.0)],
    # Rule 17(b)'s action: half of the pick's stand-on violations on colreg_converging_val
    # are "unsafe" (held to 25 m, then passed within 10 m), so how it acts in extremis:
    # slowing down or stopping as well, no port-ward course at all, or acting from a
    # little farther out (the heading still within 5 deg of its entry at 25 m) or nearer
    # (a student that anticipates the teacher's turn then turns at about 25 m).
    "3": [
        RULE17 | options
        for options in (
            {"extremis_speeds": (1.0, 0.5, 0.0)},
            {"extremis_speeds": (1.0, 0.85, 1.15, 0.5, 0.0)},
            {"extremis_turn_deg": 0.0},
            {"extremis_turn_deg": -20.0},
            {"extremis_m": 27.5},
            {"extremis_m": 30.0},
            {"extremis_m": 22.5},
            {"extremis_m": 20.0},
        )
    ],
    # Foresight (``anticipate_m``): the pick's stand-on encounters that begin late on
    # colreg_converging_val (entered at 114-120 m, steps 5-54) often drift within 1-3 steps
    # of entry: the encounter began in the middle of a give-way turn for another target.
    # With the target list reaching farther than the checks' 120 m (``--env
    # env.target_range=200``), the pilot classifies what it sees itself and acts on an
    # encounter before the checks begin it: the give-way turn is made early and the
    # stand-on hold begins before the entry.  The first row is the pick with the longer list.
    "4": [RULE17, *(RULE17 | {"anticipate_m": a} for a in (140.0, 160.0, 200.0))],
    # The late give-way pilot (``colreg_pilot_rule17_late``) with a nearer deadline for any
    # target at risk: on ``imazu`` it was seen to turn for a stand-on target in extremis at
    # 16.7 m (its 20 m deadline) while another stand-on target was 27 m off (Rule 17(a)
    # still binding), so how near that deadline may come before passes turn unsafe.
    "5": [
        PILOTS["colreg_pilot_rule17_late"] | options
        for options in ({}, {"deadline_m": 17.5}, {"deadline_m": 15.0}, {"deadline_m": 12.5})
    ],
    # Stopping the yaw at a stand-on entry (``hold_damping``): stand-on encounters that
    # begin while the pilot turns (for an off-bow goal, or back to it after giving way) are
    # judged from the heading at entry, and with the course autopilot's damping the turn
    # under way carries the heading past the 5 deg the checks allow (colreg_converging_val
    # episodes 19, 21 and 36, round 4).  Both named stand-on-first pilots, damped 1
    # (themselves), 2, 4 and 8 times.
    "6": [
        PILOTS[name] | ({"hold_damping": d} if d > 1.0 else {})
        for name in ("colreg_pilot_rule17", "colreg_pilot_rule17_late")
        for d in (1.0, 2.0, 4.0, 8.0)
    ],
    # Turning for the goal gently (``seek_limit_deg``: the set course at most that far from
    # the heading while no encounter binds), so that a stand-on encounter that begins in
    # such a turn finds little yaw to stop (the drifts of round 6 one step after entry),
    # with the yaw damped 1 and 4 times while the course is held.
    "7": [
        PILOTS[name] | {"seek_limit_deg": s} | ({"hold_damping": d} if d > 1.0 else {})
        for name in ("colreg_pilot_rule17", "colreg_pilot_rule17_late")
        for s in (5.0, 10.0, 20.0)
        for d in (1.0, 4.0)
    ],
    # Seeking the goal only on courses that pass every target ahead clear_m off
    # (``seek_clear``): the stand-on encounters that begin inside a turn back to the goal
    # (round 6) begin because that turn creates the risk.
    "8": [
        PILOTS[name] | options
        for name in ("colreg_pilot_rule17", "colreg_pilot_rule17_late")
        for options in ({}, {"seek_clear": True}, {"seek_clear": True, "hold_damping": 4.0})
    ],
    # The conflicts (own ship stands on for one target while another asks her to give way:
    # ``conflicts``): the clear-seeking late pilot gives way once a target at risk is within
    # 20 m, though the stand-on target may still be beyond the checks' 25 m, where Rule 17(a)
    # still binds.  So how near the give-way turn may wait (both deadlines lowered
    # together: round 5 lowered only the one for any target, and a give-way target still
    # ended the hold at 20 m), and, the other way, an earlier give-way deadline.
    "9": [
        PILOTS["colreg_pilot_rule17_late_clear"] | options
        for options in (
            {},
            {"deadline_m": 17.5, "give_way_deadline_m": 17.5},
            {"deadline_m": 15.0, "give_way_deadline_m": 15.0},
            {"deadline_m": 12.5, "give_way_deadline_m": 12.5},
            {"give_way_deadline_m": 25.0},
            {"give_way_deadline_m": 30.0},
        )
    ],
    # Round 9's conflict episodes on the validation suites: most "course not held" begin with
    # another target (often one own ship overtakes) 17-19 m off, inside the 20 m deadline,
    # whose predicted CPA is under clear_m (25 m) though above the safe distance (10 m).  So
    # a nearer CPA for such an emergency (``emergency_m``), with the deadlines as they are
    # and lowered.
    "10": [
        PILOTS["colreg_pilot_rule17_late_clear"] | options
        for e in (20.0, 15.0, 12.5)
        for options in ({"emergency_m": e}, {"emergency_m": e, "deadline_m": 15.0, "give_way_deadline_m": 15.0})
    ],
    # Round 10 changed nothing: those targets would pass under the safe distance (7 m in
    # colreg_converging_val episode 0, one own ship overtakes).  So the hold slows to the
    # band's slowest speed while a target at risk asks her to give way (``hold_slow``),
    # reaching it later; with the deadlines as they are and at 17.5 m.
    "11": [
        PILOTS["colreg_pilot_rule17_late_clear"] | {"hold_slow": True} | options
        for options in ({}, {"deadline_m": 17.5, "give_way_deadline_m": 17.5})
    ],
    # Round 11's pilot still leaves most stand-on courses in the conflicts for a ship it
    # overtakes (16 m off when the hold ends, the stand-on target 30-56 m off): its band
    # passed the targets ahead widest, and the stand-on target, on a collision course, set
    # that minimum.  So the band passing widest the targets that ask for a give-way turn
    # (``hold_for_give_way``), with and without the slow hold.
    "12": [
        PILOTS[name] | {"hold_for_give_way": True} | options
        for name in ("colreg_pilot_rule17_late_clear", "colreg_pilot_rule17_late_slow")
        for options in ({}, {"hold_slow": False} if name.endswith("slow") else {"hold_slow": True})
    ],
    # Round 12 changed nothing, and the reason: the candidate courses are 5 deg apart from
    # the present heading, so the hold's 4 deg band about the origin holds one or two
    # (with the heading on the origin, the origin alone) and the hold chooses mostly a
    # speed.  So band_courses more courses spanning the band about the origin, with and
    # without hold_for_give_way.
    "13": [
        PILOTS[name] | {"band_courses": b} | options
        for name in ("colreg_pilot_rule17_late_clear", "colreg_pilot_rule17_late_slow")
        for b in (5, 9)
        for options in ({}, {"hold_for_give_way": True})
    ],
}


def both_duties(types) -> bool:
    """Whether an episode's latched encounter types (``colreg.ENCOUNTERS`` names) oblige own
    ship to keep course and speed for one target (``colreg.stands_on``) and to manoeuvre
    for another (any other type but none)."""
    kinds = np.array([colreg.ENCOUNTERS.index(t) for t in types], np.int32)
    keep = colreg.stands_on(kinds)
    return bool(keep.any() and (~keep & (kinds != colreg.NONE)).any())


def conflicts(per_episode) -> dict:
    """Episodes (``summarise``'s ``per_episode``) in which own ship both stands on for one
    target and must manoeuvre for another (Imazu cases 10, 11, 16, 19 and 21 are of this
    kind): how many, how many passed, and how many passed with every encounter compliant."""
    mixed = [e for e in per_episode if both_duties(e["types"])]
    return {
        "episodes": len(mixed),
        "passed": sum(bool(e["passed"]) for e in mixed),
        "passed_and_compliant": sum(bool(e["passed"] and e["compliant"]) for e in mixed),
    }


def sail_variants(make_pilot, variants, envs, episodes: int = 50) -> list:
    """One row per options dict of ``variants``: :data:`METRICS` and the episodes passed and
    compliant on each suite of ``envs`` (suite -> (env, params), ``episodes`` scenarios
    each) of the pilot ``make_pilot(env, params, **options)``, and their sum over the
    suites; each row printed as it comes, with its seconds."""
    rows = []
    for options in variants:
        row = {"options": options, "passed_and_compliant": 0, "conflicts_passed_and_compliant": 0}
        t0 = time.perf_counter()
        for suite, (env, params) in envs.items():
            pilot = make_pilot(env, params, **options)
            (episodes_,) = evaluation.evaluate_params(pilot, {"unused": jnp.zeros(1)}, env, params, episodes)
            m = evaluation.summarise(episodes_)
            both = conflicts(m["per_episode"])
            row[suite] = {k: m[k] for k in METRICS} | {
                "passed_and_compliant": m["passed_and_compliant"],
                "conflicts": both,
            }
            row["passed_and_compliant"] += m["passed_and_compliant"]
            row["conflicts_passed_and_compliant"] += both["passed_and_compliant"]
        rows.append(row)
        cells = " | ".join(
            f"{row[s]['success_rate']:.2f} {row[s]['passed_rate']:.2f} {row[s]['compliance_rate']:.3f} "
            f"{row[s]['compliance_stand_on']:.3f} {row[s]['passed_and_compliant']} "
            f"{row[s]['conflicts']['passed_and_compliant']}/{row[s]['conflicts']['episodes']}"
            for s in envs
        )
        total = f"{row['passed_and_compliant']} (conflicts {row['conflicts_passed_and_compliant']})"
        print(f"{json.dumps(options)} | {cells} | {total} ({time.perf_counter() - t0:.0f} s)", flush=True)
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
    ap.add_argument("--round", default="1", choices=tuple(ROUNDS), help="which variants: ROUNDS")
    ap.add_argument("--only", default=None, help="comma-separated indices into the round's variants")
    ap.add_argument("--env", nargs="*", default=[], help="more overrides of the suites' env, env.x=y")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    extra = (f"env.steering={args.steering}", *args.env)
    envs = {suite: colreg_study.pilot_eval_env(suite, extra) for suite in SUITES}
    pool = ROUNDS[args.round]
    variants = pool if args.only is None else [pool[int(i)] for i in args.only.split(",")]
    rows = sail_variants(ColregPilot.for_env, variants, envs)
    pick = best_eligible(rows, SUITES, args.min_success)
    print(
        "columns per suite: success, passed, compliance, stand-on compliance, passed and compliant, "
        "conflict episodes passed and compliant / conflict episodes"
    )
    chosen = json.dumps(pick["options"]) if pick else "none (no variant is eligible)"
    print(f"pick (success >= {args.min_success} on both): {chosen}")
    if args.json:
        out = {"suites": SUITES, "steering": args.steering, "env": args.env, "rows": rows, "pick": pick}
        write_json(args.json, out | {"jax": jax.__version__})


if __name__ == "__main__":
    main()
