#!/usr/bin/env python
"""How many Imazu cases can be passed with a compliant manoeuvre at all, under this
project's rules and vessel model?  A bound for the traffic study's target (all 22 passed,
at least 20 compliant), measured by search rather than by learning.

Every case is sailed with each plan of a family of simple scripted manoeuvres, with the
propeller held at the speed own ship starts with (her design speed, at which the
encounters are timed; a stand-on vessel must keep her speed): steer for the goal (rudder
proportional to the goal bearing, yaw damped) until ``t_turn``, then hold a starboard
rudder ``rudder`` for ``turn_s`` seconds, then damp the yaw (no goal seeking) for
``hold_s`` seconds, then steer for the goal again; plus the plan that never manoeuvres.
Starboard only, since a port turn breaks Rules 14-17 in every
Imazu case but the overtaking ones.  Each (case, plan) episode is judged by the same
evaluator and compliance checks as a trained policy (``usv_jax.evaluation``); a case is
feasible in this family if some plan passes it (goal reached, never within 10 m) with
every encounter compliant.  Also printed: the best single plan for all 22 cases at once
(a manoeuvre blind to the case it is in).  A case infeasible here may still be feasible for a policy
that manoeuvres otherwise (a speed change, a turn in two steps); a feasible one shows a
manoeuvre the checks accept.

With ``--suite`` another held-out traffic suite is searched the same way, its scenarios in
place of the cases (the stand-on scenarios of ``colreg_crossing_val``: how many a
learner could stand on in by the rules).

With ``--pool`` a family's training pool (the env's default pool, the one training
uses) is searched instead, and the JSON also carries one plan per scenario, picked by
:func:`teacher_plans`, for the plan teacher (``usv_jax.agents.plan_teacher``,
``PPOConfig.teacher="colreg_plans"``, ``teacher_plans=`` the file).  On
``colreg_converging`` (2026-12-22, 2-core AMD EPYC, 14 min): all 64 scenarios passed by
some plan, 54 passed with every encounter compliant, 12 distinct plans picked; the best
single plan (full starboard rudder at 22.5 s for 4 s, a 10 s hold) passes 32 compliantly.

    python experiments/imazu_feasibility.py --json experiments/results/imazu_feasibility.json
    python experiments/imazu_feasibility.py --suite colreg_crossing_val \
        --json experiments/results/colreg/feasibility_colreg_crossing_val.json
    python experiments/imazu_feasibility.py --pool colreg_converging --chunks 4 \
        --json experiments/results/colreg/plan_teacher_colreg_converging.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import os

import jax
import jax.numpy as jnp
import numpy as np

from usv_jax.agents.plan_teacher import PLAN_FIELDS, plan_action, pool_identity
from usv_jax.evaluation import evaluate_params, summarise
from usv_jax.training.config import EnvConfig


def plans():
    """(t_turn s, rudder, turn_s, hold_s) of every plan; the first never manoeuvres."""
    grid = itertools.product(
        np.arange(0.0, 47.5, 2.5),  # start of the turn [s]
        (0.3, 0.6, 1.0),  # starboard rudder (fraction of the maximum)
        (4.0, 8.0, 12.0, 16.0, 24.0),  # turn length [s]
        (0.0, 10.0, 20.0),  # yaw-damped hold after the turn [s]
    )
    return [(1e9, 0.0, 0.0, 0.0)] + [tuple(float(v) for v in p) for p in grid]


class PlanPolicy:
    """An ``algo`` for the evaluator: episode j sails plan ``j // cases`` of ``table``
    (case ``j % cases``); the carry counts steps."""

    def __init__(self, table, dt, throttle, cases):
        self.table, self.dt, self.throttle = jnp.asarray(table, jnp.float32), float(dt), float(throttle)
        self.cases = int(cases)

    def init_carry(self, n):
        return jnp.zeros((n,), jnp.int32)

    def act(self, params, carry, obs, reset):
        t = carry.astype(jnp.float32) * self.dt
        plan = self.table[jnp.arange(obs.shape[0]) // self.cases]
        return carry + 1, plan_action(plan, t, obs, self.throttle)


def sail(env, params, table, chunks: int = 1):
    """Per-episode summaries of every (plan, case) of ``table`` on ``env``'s scenarios,
    episode ``p * cases + k`` = plan p in case k; in ``chunks`` calls (same program).  Each
    summary also has ``first_sighting_s``: the time [s] some target first came within the
    classifier's ``range_max`` (the observation's range), inf if none did."""
    cases = env.num_scenarios
    policy_of = lambda t: PlanPolicy(t, params.dt, env.start_rps / float(params.vessel.n_max), cases)  # noqa: E731
    size = -(-len(table) // chunks)
    out = []
    for c in range(chunks):
        part = table[c * size : (c + 1) * size]
        part = part + [part[-1]] * (size - len(part))  # pad: one shape, one compilation
        (episodes,) = evaluate_params(policy_of(part), {"x": jnp.zeros((1,))}, env, params, cases * size)
        in_sight = np.min(episodes["traffic_ranges"], axis=-1) < env.colreg_params.range_max  # [steps, episodes]
        sighted = np.where(in_sight.any(0), np.argmax(in_sight, 0) * params.dt, np.inf)
        out += [{**e, "first_sighting_s": float(t)} for e, t in zip(summarise(episodes)["per_episode"], sighted)]
    return out[: cases * len(table)]


def teacher_plans(per_episode, table, cases):
    """One plan per case for ``PlanTeacher``, by a rule fixed before any search was run:
    among the plans that pass the case with every encounter compliant, the one that does
    so in most cases of the pool (one manoeuvre for as many scenarios as can share it, so
    the student imitates few); if none, the same among the plans that pass it; if none,
    the plan passed and compliant in most cases (the best single plan).  Ties: the
    earlier plan of :func:`plans`."""
    good = np.asarray(
        [[e["passed"] and e["compliant"] for e in per_episode[p * cases : (p + 1) * cases]] for p in range(len(table))]
    )
    passed = np.asarray([[e["passed"] for e in per_episode[p * cases : (p + 1) * cases]] for p in range(len(table))])
    shared_good, shared_passed = good.sum(1), passed.sum(1)
    picks, kinds = [], []
    for k in range(cases):
        if good[:, k].any():
            picks.append(int(np.argmax(np.where(good[:, k], shared_good, -1)))), kinds.append("passed_and_compliant")
        elif passed[:, k].any():
            picks.append(int(np.argmax(np.where(passed[:, k], shared_passed, -1)))), kinds.append("passed")
        else:
            picks.append(int(np.argmax(shared_good))), kinds.append("none")
    return picks, kinds


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    ap.add_argument("--suite", default="imazu", help="a held-out suite of a traffic family (default imazu)")
    ap.add_argument(
        "--pool",
        default=None,
        help="search a traffic family's training pool instead (the env's default pool) and write "
        "the plan of each scenario for PlanTeacher (PPOConfig.teacher=colreg_plans) into --json",
    )
    ap.add_argument("--chunks", type=int, default=1, help="sail the plans in this many calls (memory)")
    args = ap.parse_args()
    if args.pool:
        env, params = EnvConfig(scenario=args.pool, ray_velocity=True).make()
    else:
        env, params = EnvConfig(scenario="imazu", ray_velocity=True).make_eval(args.suite)
    table = plans()
    cases = env.num_scenarios
    per_episode = sail(env, params, table, args.chunks)
    rows = []
    for k in range(cases):
        runs = [per_episode[p * cases + k] for p in range(len(table))]
        ok = [p for p, e in enumerate(runs) if e["passed"] and e["compliant"]]
        passed = [p for p, e in enumerate(runs) if e["passed"]]
        # Until its turn a plan sails the straight run, so it sights the targets when that does.
        sighted = runs[0]["first_sighting_s"]
        ok_in_sight = [p for p in ok if table[p][0] >= sighted]
        rows.append(
            {
                "case": k + 1,
                "types": runs[0]["types"],
                "plans_passed": len(passed),
                "plans_passed_and_compliant": len(ok),
                "first_sighting_s": sighted,
                "plans_passed_and_compliant_turning_in_sight": len(ok_in_sight),
                "example_plan": None if not ok else dict(zip(PLAN_FIELDS, table[ok[0]])),
                "straight_passed": bool(runs[0]["passed"]),
                "straight_min_distance": runs[0]["min_distance"],
            }
        )
        print(
            f"case {k + 1:2d} {','.join(runs[0]['types']):40s} passed by {len(passed):3d} plans, "
            f"passed and compliant by {len(ok):3d} ({len(ok_in_sight):3d} turning after the first target is in "
            f"sight at {sighted:.1f} s)"
        )
    # The best single plan for all cases (a manoeuvre that ignores which case it is in).
    score = [
        sum(per_episode[p * cases + k]["passed"] and per_episode[p * cases + k]["compliant"] for k in range(cases))
        for p in range(len(table))
    ]
    best = int(np.argmax(score))
    print(f"best single plan {table[best]}: {score[best]} of {cases} cases passed and compliant")
    feasible = sum(c["plans_passed_and_compliant"] > 0 for c in rows)
    passable = sum(c["plans_passed"] > 0 for c in rows)
    in_sight = sum(c["plans_passed_and_compliant_turning_in_sight"] > 0 for c in rows)
    print(
        f"{len(table)} plans: {passable} of {cases} cases passed by some plan, {feasible} passed and compliant, "
        f"{in_sight} of them by a plan that turns once a target is in sight"
    )
    extra = {}
    if args.pool:
        picks, kinds = teacher_plans(per_episode, table, cases)
        extra = {
            **pool_identity(env),
            "teacher_plans": [dict(zip(PLAN_FIELDS, table[p])) for p in picks],
            "plan_verdicts": kinds,
        }
        print(
            f"teacher: {kinds.count('passed_and_compliant')} of {cases} scenarios passed and compliant, "
            f"{kinds.count('passed')} passed only, {len(set(picks))} distinct plans"
        )
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(
                {
                    "suite": args.pool or args.suite,
                    "plans": len(table),
                    "cases_passed_by_some_plan": passable,
                    "cases_passed_and_compliant_by_some_plan": feasible,
                    "cases_passed_and_compliant_turning_in_sight": in_sight,
                    "best_single_plan": dict(zip(PLAN_FIELDS, table[best])),
                    "best_single_plan_cases": score[best],
                    "cases": rows,
                    "jax": jax.__version__,
                    **extra,
                },
                f,
                indent=1,
            )


if __name__ == "__main__":
    main()
