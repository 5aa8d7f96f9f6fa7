#!/usr/bin/env python
"""Does the reward pay more for standing on by the rules than for turning away early?

The stand-on scenarios of a held-out crossing suite (one target crossing from port) are
sailed with every scripted plan of ``experiments/imazu_feasibility.py`` (steer for the
goal, one starboard turn of a given rudder, start and length, a yaw-damped hold, the
propeller at the start's speed), and each episode's discounted return is computed under
the training reward of a configuration (``--set env.reward.<term>=<weight>``, as for
``usv-jax train``).  Per scenario: the best return among the plans that pass it
compliantly (goal reached, the encounter's verdict +1: course and speed held to the
extremis range, no port turn after it, never within the safe distance) and the best
among those that break a rule.  If the second is higher in most scenarios, a learner
that finds the reward's optimum turns away early and the reward is what to change; if
the first is, the reward already asks for the manoeuvre and the learner misses it.

    python experiments/standon_returns.py --suite colreg_crossing_val --set \\
        env.reward.colreg_port=1 env.reward.colreg_stand_on=0.25 env.reward.stand_on_cap=12 \\
        env.reward.colreg_extremis=1 env.reward.colreg_verdict=30
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from imazu_feasibility import PlanPolicy, plans  # noqa: E402

from usv_jax.training.config import TrainConfig, apply_overrides  # noqa: E402
from usv_jax.world import colreg  # noqa: E402
from usv_jax.world.scenarios import TARGET_SPEED_OS  # noqa: E402


def _start_type(sc) -> int:
    """The encounter type of a one-target scenario at t = 0, however far the target."""
    far = colreg.ColregParams(range_max=1e4, tcpa_max=1e3)
    v_os = TARGET_SPEED_OS * (sc.goal - sc.start[:2]) / np.linalg.norm(sc.goal - sc.start[:2])
    centre, v = np.mean(np.asarray(sc.polygons[0]), axis=0), sc.polygon_cruise[0]
    g = colreg.geometry(
        jnp.asarray(sc.start[:2]),
        sc.start[2],
        jnp.asarray(v_os),
        jnp.asarray(centre),
        np.arctan2(v[1], v[0]),
        jnp.asarray(v),
    )
    return int(colreg.classify(g, far))


def sail(env, params, policy, indices, gamma, steps):
    """Discounted return, success, and the sum of the per-encounter verdicts (+1 kept, -1
    broken) of one episode of at most ``steps`` control periods per boat, boat i on
    scenario ``indices[i]``."""
    obs, state = jax.vmap(env.reset_to, in_axes=(0, None))(indices, params)
    carry = policy.init_carry(indices.shape[0])
    # One set of keys for every step: these scenarios draw nothing (no drifting obstacles,
    # targets that keep course), and an episode's auto-reset comes after it is counted.
    keys = jax.random.split(jax.random.key(0), indices.shape[0])

    def body(c, t):
        obs, state, carry, alive, ret, success, verdict = c
        carry, action = policy.act(None, carry, obs, jnp.zeros_like(alive))
        obs, state, reward, term, trunc, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(keys, state, action, params)
        ret = ret + jnp.where(alive, gamma**t * reward, 0.0)
        success = success | (alive & info["success"])
        verdict = verdict + jnp.where(alive, info["reward_terms"]["colreg_verdict"], 0.0)
        alive = alive & ~(term | trunc)
        return (obs, state, carry, alive, ret, success, verdict), None

    n = indices.shape[0]
    init = (obs, state, carry, jnp.ones(n, bool), jnp.zeros(n), jnp.zeros(n, bool), jnp.zeros(n))
    out, _ = jax.lax.scan(body, init, jnp.arange(steps, dtype=jnp.float32))
    return out[4], out[5], out[6]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="colreg_crossing_val")
    ap.add_argument("--set", nargs="*", default=[], help="env.reward.<term>=<weight> overrides of the reward")
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    cfg = apply_overrides(TrainConfig(), ["env.ray_velocity=true", "env.rudder_only=true", *args.set])
    env, params = cfg.env.make_eval(args.suite)
    # The scenarios whose (single) target own ship stands on for, classified at the start
    # with own ship on her route at the speed the encounters are timed for.
    cases = np.asarray([i for i, sc in enumerate(env.scenarios) if _start_type(sc) == colreg.STAND_ON])
    table = plans()
    policy = PlanPolicy(table, params.dt, env.start_rps / float(params.vessel.n_max), len(cases))
    indices = jnp.asarray(np.tile(cases, len(table)))
    run = jax.jit(sail, static_argnums=(0, 2, 5))
    out = run(env, params, policy, indices, args.gamma, int(params.max_steps))
    ret, success, verdict = (np.asarray(x) for x in out)
    rows, wins = [], 0
    for j, case in enumerate(cases):
        r, s, v = ret[j :: len(cases)], success[j :: len(cases)], verdict[j :: len(cases)]
        kept, broke = s & (v > 0), v < 0
        best_kept = float(r[kept].max()) if kept.any() else None
        best_broke = float(r[broke].max()) if broke.any() else None
        best = int(np.argmax(r))
        wins += bool(kept[best])
        rows.append(
            {
                "scenario": int(case),
                "plans_compliant": int(kept.sum()),
                "best_return_compliant": best_kept,
                "best_return_violating": best_broke,
                "best_plan_is_compliant": bool(kept[best]),
                "best_plan": dict(zip(("t_turn_s", "rudder", "turn_s", "hold_s"), table[best])),
            }
        )
        fmt = lambda x: "-" if x is None else f"{x:8.2f}"  # noqa: E731
        print(
            f"scenario {case:2d}: {kept.sum():3d} compliant plans, best return compliant {fmt(best_kept)}, "
            f"violating {fmt(best_broke)}; the reward's best plan is {'compliant' if kept[best] else 'not compliant'}"
        )
    feasible = sum(r["plans_compliant"] > 0 for r in rows)
    print(
        f"{len(cases)} stand-on scenarios, {feasible} with a compliant plan; the reward's best is compliant in {wins}"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"suite": args.suite, "set": args.set, "gamma": args.gamma, "scenarios": rows}, f, indent=1)


if __name__ == "__main__":
    main()
