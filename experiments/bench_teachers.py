#!/usr/bin/env python
"""What a scripted COLREG teacher costs per boat-step: the env alone, and the env sailed by
the rule-based pilot (``colreg_pilot``) and by the planning pilot (``colreg_planner``), on
``colreg_mixed`` with the traffic study's observation and the ``"ais_encounter_heading"``
target list, ``--boats`` boats under one jitted scan each.  A teacher of the kickstarted
runs (``agent.teacher``) acts on every boat at every step of every rollout, so its rate
bounds the training's.  Timed with ``usv_jax.bench.timed_windows`` (windows of at least 5 s,
3 repeats, the sides alternating; compilation apart).

    python experiments/bench_teachers.py --json experiments/results/bench_teachers_cpu.json
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(__file__))
import colreg_study  # noqa: E402

from usv_jax import machine  # noqa: E402
from usv_jax.agents.colreg_pilot import ColregPilot  # noqa: E402
from usv_jax.agents.colreg_planner import ColregPlanner  # noqa: E402
from usv_jax.bench import Side, fmt_rate, timed_windows  # noqa: E402
from usv_jax.training.runs import write_json  # noqa: E402


def sailed_side(env, params, teacher, boats: int, steps: int, seed: int = 0) -> Side:
    """``steps`` env steps of ``boats`` boats, each acting on ``teacher``'s action (None:
    the env alone, with zero actions), under one jitted scan."""

    def run(carry):
        key, state, obs, t_carry, reset = carry
        key, k = jax.random.split(key)

        def body(c, k):
            state, obs, t_carry, reset = c
            if teacher is None:
                action = jnp.zeros((boats, 2))
            else:
                t_carry, action = teacher.act(None, t_carry, obs, reset)
            obs, state, _, _, _, info = env.step_batch(k, state, action, params)
            return (state, obs, t_carry, info["done"]), None

        (state, obs, t_carry, reset), _ = jax.lax.scan(body, (state, obs, t_carry, reset), jax.random.split(k, steps))
        return key, state, obs, t_carry, reset

    k0, k1 = jax.random.split(jax.random.key(seed))
    obs, state = env.reset_batch(k0, boats, params)
    t_carry = None if teacher is None else teacher.init_carry(boats)
    init = (k1, state, obs, t_carry, jnp.ones((boats,), bool))
    t0 = time.perf_counter()
    compiled = jax.jit(run).lower(init).compile()
    return Side(compiled, init, boats * steps, time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boats", type=int, default=256)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    env, params = colreg_study.pilot_eval_env("colreg_mixed_val", colreg_study.HEADING_OBS)
    teachers = {
        "env alone": (None, 32),
        "env + colreg_pilot": (ColregPilot.for_env(env, params), 32),
        "env + colreg_planner": (ColregPlanner.for_env(env, params), 1),
    }
    sides = {name: sailed_side(env, params, t, args.boats, steps) for name, (t, steps) in teachers.items()}
    rates = timed_windows(sides, args.seconds, args.repeats)
    m = machine.info()
    print(f"boat-steps/s, {args.boats} boats, colreg_mixed_val; {machine.describe(m)}")
    for name, r in rates.items():
        print(f"  {name:<22} {fmt_rate(r['median'], r['min'], r['max'])}  (compile {sides[name].compile_s:.1f} s)")
    if args.json:
        rows = {name: {**r, "compile_s": sides[name].compile_s} for name, r in rates.items()}
        write_json(args.json, {"benchmark": "teachers", "boats": args.boats, "machine": m, "rows": rows})


if __name__ == "__main__":
    main()
