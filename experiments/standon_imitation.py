#!/usr/bin/env python
"""How a kickstarted student breaks Rule 17, against its teacher's labels on the same
observations (validation suites only).

Sails the first seed of the run in ``RUN_DIR`` on ``SUITE`` (50 episodes) and at every step
also asks the scripted pilot ``TEACHER`` (one of ``usv_jax.agents.colreg_pilot.PILOTS``)
for its action on the student's observation, as the kickstarted rollout does.  For every
latched stand-on encounter, before the target is within the extremis range (25 m): the
first step at which own heading is more than
``stand_on_tolerance`` (5 deg) off its value at entry (the check of
``usv_jax.world.colreg.compliance``), the mean rudder of student and teacher over the 5 s
before it, and, over the steps held, the mean absolute difference of the two rudders.

    python experiments/standon_imitation.py RUN_DIR colreg_converging_val colreg_pilot_rule17
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from usv_jax.agents.colreg_pilot import ColregPilot
from usv_jax.training import runs
from usv_jax.world import colreg

BEFORE_S = 5.0  # the window before the heading leaves the tolerance [s]


def sail(run_dir: str, suite: str, teacher_name: str, episodes: int = 50) -> tuple:
    """(records, control period [s]): per step, while any episode runs, (alive [n],
    encounter types [n, K], own heading off each encounter's entry [n, K] deg, student
    rudder [n], teacher rudder [n], range to each target's centre [n, K] m)."""
    cfg, algo, state = runs.load_run(run_dir)
    params = jax.tree.map(lambda x: x[0], algo.params_of(state))
    env, env_params = cfg.env.make_eval(suite)
    teacher = ColregPilot.named(teacher_name, env, env_params)

    @jax.jit
    def step(key, s, obs, s_carry, t_carry, reset):
        s_carry, action = algo.act(params, s_carry, obs, reset)
        t_carry, label = teacher.act(None, t_carry, obs, reset)
        obs, s_next, _, _, _, info = env.step_batch(key, s, action, env_params)
        off = jnp.degrees(colreg.wrap(s.vessel.psi[:, None] - s.encounter_heading))
        centres = jax.vmap(lambda o: colreg.targets_of(o)[0])(s.obstacles)
        ranges = jnp.linalg.norm(centres - jnp.stack([s.vessel.x, s.vessel.y], -1)[:, None], axis=-1)
        return s_next, obs, s_carry, t_carry, info["done"], (s.encounter, off, action[:, 1], label[:, 1], ranges)

    obs, s = jax.vmap(env.reset_to, in_axes=(0, None))(jnp.arange(episodes), env_params)
    s_carry, t_carry = algo.init_carry(episodes), teacher.init_carry(episodes)
    reset = jnp.ones((episodes,), bool)
    alive = np.ones(episodes, bool)
    key = jax.random.PRNGKey(0)
    records = []
    while alive.any() and len(records) < int(env_params.max_steps):
        key, k = jax.random.split(key)
        s, obs, s_carry, t_carry, done, out = step(k, s, obs, s_carry, t_carry, reset)
        records.append((alive.copy(), *(np.asarray(x) for x in out)))
        alive &= ~np.asarray(done)
        reset = jnp.zeros((episodes,), bool)
    return records, float(env_params.dt)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("suite")
    ap.add_argument("teacher")
    args = ap.parse_args()
    if not args.suite.endswith("_val"):
        ap.error(f"suite={args.suite!r}: validation suites (*_val) only")
    rules = colreg.ColregParams()
    tolerance = np.degrees(rules.stand_on_tolerance)
    records, dt = sail(args.run_dir, args.suite, args.teacher)
    before = int(round(BEFORE_S / dt))
    n, k = records[0][1].shape
    breaks, gaps, encounters = [], [], 0
    for i in range(n):
        for j in range(k):
            # Latched, up to the first step within the extremis range (then she must act).
            latched = [t for t, r in enumerate(records) if r[0][i] and r[1][i, j] == colreg.STAND_ON]
            inside = [t for t in latched if records[t][5][i, j] < rules.extremis_range]
            on = [t for t in latched if not inside or t < inside[0]]
            if not on:
                continue
            encounters += 1
            off = [t for t in on if abs(records[t][2][i, j]) > tolerance]
            held = [t for t in on if not off or t < off[0]]
            if held:
                gaps.append(np.mean([abs(records[t][3][i] - records[t][4][i]) for t in held]))
            if off:
                window = range(max(on[0], off[0] - before), off[0]) or range(off[0], off[0] + 1)
                student = np.mean([records[t][3][i] for t in window])
                teacher = np.mean([records[t][4][i] for t in window])
                breaks.append((i, j, (off[0] - on[0]) * dt, student, teacher))
    print(f"stand-on encounters {encounters}; heading off by more than {tolerance:.0f} deg in {len(breaks)}")
    if breaks:
        print(f"seconds after entry at the break: median {np.median([b[2] for b in breaks]):.1f}")
        print(
            f"mean rudder over the {BEFORE_S:g} s before it: student {np.mean([b[3] for b in breaks]):.3f}, "
            f"teacher {np.mean([b[4] for b in breaks]):.3f}"
        )
    if gaps:
        print(f"while held: mean |student - teacher| rudder {np.mean(gaps):.3f}")
    for i, j, after, student, teacher in breaks[:12]:
        print(f"  episode {i} slot {j}: off after {after:.1f} s; rudder before: {student:.2f}, teacher {teacher:.2f}")


if __name__ == "__main__":
    main()
