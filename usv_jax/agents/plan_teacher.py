"""Scripted manoeuvre plans: the family ``experiments/imazu_feasibility.py`` searches, and a
teacher that sails, in each scenario of a training pool, the plan a search found for it.

A plan is four numbers ``(t_turn s, rudder, turn_s s, hold_s s)``: steer for the goal
(rudder proportional to the goal bearing, yaw damped) until ``t_turn``, then hold the
starboard rudder ``rudder`` (a fraction of the maximum) for ``turn_s`` seconds, then damp
the yaw (no goal seeking) for ``hold_s`` seconds, then steer for the goal again, the
propeller held at the revolutions own ship starts with (a stand-on vessel keeps her
speed).  :func:`plan_action` is that rule on the ego observation and the episode time.

:class:`PlanTeacher` (``PPOConfig.teacher="colreg_plans"``) holds one plan per scenario of
the env's pool and acts, for each boat, with the plan of the scenario that boat is sailing
(``EnvState.scenario_index``) at the episode's time (``EnvState.step``): an oracle that
knows which scenario it is in, which the student imitating it does not (the student sees
only its observations).  The plans come from a search over the pool
(``experiments/imazu_feasibility.py --pool``), written to a JSON file that names the pool
it was searched on; :meth:`PlanTeacher.from_file` refuses a file whose pool is not the
env's.
"""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
from flax import struct

from usv_jax.dynamics.actuators import COURSE_GAIN, YAW_DAMPING  # rudder per unit of r L / U0

PLAN_FIELDS = ("t_turn_s", "rudder", "turn_s", "hold_s")
# Steering for the goal is the env's course autopilot set on the goal's bearing: rudder per
# rad of goal bearing (so a set course of 0 with steering="course" sails the same rudder).
SEEK_GAIN = COURSE_GAIN


def seek_and_damp(bearing, yaw):
    """(steer for the goal, damp the yaw): a plan's rudder commands outside its turn, from
    the goal bearing [rad] (+ = starboard) and the yaw rate r L / U0."""
    seek = jnp.clip(SEEK_GAIN * bearing - YAW_DAMPING * yaw, -1.0, 1.0)
    return seek, jnp.clip(-YAW_DAMPING * yaw, -1.0, 1.0)


def plan_action(plan, t, obs, throttle):
    """The action [n, 2] of plans ``plan`` [n, 4] at episode time ``t`` [n] (s) on ego
    observations ``obs`` [n, D]; ``throttle``: the propeller command (a fraction of n_max)."""
    t_turn, rudder, turn_s, hold_s = (plan[:, i] for i in range(4))
    bearing = jnp.arctan2(obs[:, 2], obs[:, 1])  # goal bearing in the body frame, + = starboard
    seek, damp = seek_and_damp(bearing, obs[:, 5])  # obs[5]: r L / U0
    turning = (t >= t_turn) & (t < t_turn + turn_s)
    holding = (t >= t_turn + turn_s) & (t < t_turn + turn_s + hold_s)
    rudder_cmd = jnp.where(turning, rudder, jnp.where(holding, damp, seek))
    return jnp.stack([jnp.full_like(rudder_cmd, throttle), rudder_cmd], -1)


def pool_identity(env) -> dict:
    """What names an env's training pool: its family and scenario seeds."""
    return {"scenario": env.scenario, "scenario_seeds": [int(s) for s in env.scenario_seeds]}


class PlanTeacher(struct.PyTreeNode):
    """Sails plan ``table[k]`` in scenario ``k`` of the env's pool (see the module)."""

    table: jnp.ndarray  # [S, 4] one plan per pool scenario
    dt: float = struct.field(pytree_node=False)  # control period [s]
    throttle: float = struct.field(pytree_node=False)  # propeller command, fraction of n_max

    @classmethod
    def from_file(cls, path: str, env, params):
        """The teacher of the plan table in ``path`` (written by ``imazu_feasibility.py
        --pool``) for ``env``, whose pool must be the one searched."""
        if env.steering != "rudder":
            raise ValueError(f"PlanTeacher needs env steering='rudder' (here steering={env.steering!r})")
        try:
            with open(path) as f:
                saved = json.load(f)
        except OSError as e:
            raise ValueError(f"PPOConfig.teacher_plans={path!r} cannot be read: {e.strerror}") from None
        want = pool_identity(env)
        got = {k: saved.get(k) for k in want}
        if got != want:
            raise ValueError(
                f"PPOConfig.teacher_plans={path!r} was searched on pool {got['scenario']!r} with "
                f"{len(got['scenario_seeds'] or [])} seeds, not this env's pool ({want['scenario']!r}, "
                f"{len(want['scenario_seeds'])} seeds, or other seeds): search it again with "
                "experiments/imazu_feasibility.py --pool"
            )
        table = np.asarray([[p[k] for k in PLAN_FIELDS] for p in saved["teacher_plans"]], np.float32)
        return cls(jnp.asarray(table), float(params.dt), env.start_rps / float(params.vessel.n_max))

    def init_carry(self, n: int):
        return jnp.zeros((n,), jnp.int32)  # unused: the env state has the time and the scenario

    def act(self, params, carry, obs, reset, env_state):
        """(carry, action [n, 2]) for the boats in ``env_state`` (batched) on ``obs``."""
        del params, reset
        t = env_state.step.astype(jnp.float32) * self.dt
        return carry, plan_action(self.table[env_state.scenario_index], t, obs, self.throttle)
