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

    python experiments/imazu_feasibility.py --json experiments/results/imazu_feasibility.json
    python experiments/imazu_feasibility.py --suite colreg_crossing_val \
        --json experiments/results/colreg/feasibility_colreg_crossing_val.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import os

import jax
import jax.numpy as jnp
import numpy as np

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
        t_turn, rudder, turn_s, hold_s = (plan[:, i] for i in range(4))
        bearing = jnp.arctan2(obs[:, 2], obs[:, 1])  # goal bearing in the body frame, + = starboard
        yaw = obs[:, 5]  # r L / U0
        seek = jnp.clip(2.0 * bearing - 1.0 * yaw, -1.0, 1.0)
        damp = jnp.clip(-1.0 * yaw, -1.0, 1.0)
        turning = (t >= t_turn) & (t < t_turn + turn_s)
        holding = (t >= t_turn + turn_s) & (t < t_turn + turn_s + hold_s)
        action = jnp.where(turning, rudder, jnp.where(holding, damp, seek))
        return carry + 1, jnp.stack([jnp.full_like(action, self.throttle), action], -1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    ap.add_argument("--suite", default="imazu", help="a held-out suite of a traffic family (default imazu)")
    args = ap.parse_args()
    env, params = EnvConfig(scenario="imazu", ray_velocity=True).make_eval(args.suite)
    table = plans()
    cases = env.num_scenarios
    policy = PlanPolicy(table, params.dt, env.start_rps / float(params.vessel.n_max), cases)
    (episodes,) = evaluate_params(policy, {"x": jnp.zeros((1,))}, env, params, cases * len(table))
    per_episode = summarise(episodes)["per_episode"]
    rows = []
    for k in range(cases):
        runs = [per_episode[p * cases + k] for p in range(len(table))]
        ok = [p for p, e in enumerate(runs) if e["passed"] and e["compliant"]]
        passed = [p for p, e in enumerate(runs) if e["passed"]]
        rows.append(
            {
                "case": k + 1,
                "types": runs[0]["types"],
                "plans_passed": len(passed),
                "plans_passed_and_compliant": len(ok),
                "example_plan": None if not ok else dict(zip(("t_turn_s", "rudder", "turn_s", "hold_s"), table[ok[0]])),
                "straight_passed": bool(runs[0]["passed"]),
                "straight_min_distance": runs[0]["min_distance"],
            }
        )
        print(
            f"case {k + 1:2d} {','.join(runs[0]['types']):40s} passed by {len(passed):3d} plans, "
            f"passed and compliant by {len(ok):3d}"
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
    print(f"{len(table)} plans: {passable} of {cases} cases passed by some plan, {feasible} passed and compliant")
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(
                {
                    "suite": args.suite,
                    "plans": len(table),
                    "cases_passed_by_some_plan": passable,
                    "cases_passed_and_compliant_by_some_plan": feasible,
                    "best_single_plan": dict(zip(("t_turn_s", "rudder", "turn_s", "hold_s"), table[best])),
                    "best_single_plan_cases": score[best],
                    "cases": rows,
                    "jax": jax.__version__,
                },
                f,
                indent=1,
            )


if __name__ == "__main__":
    main()
