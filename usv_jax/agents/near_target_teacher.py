"""A kickstarting teacher whose labels near a target vessel are the planning pilot's.

The planner (:class:`usv_jax.agents.colreg_planner.ColregPlanner`) stands on and times its
extremis turn where the learned students do not, but it costs about 14 ms of CPU per
boat-step (a search over some 900 whole manoeuvres), far too much to label every step of a
rollout.  The steps that decide Rule 17 are few: those within some tens of metres of a
target.  :class:`NearTargetPlanner` wraps another teacher (``base``, e.g. the run's frozen
start, :class:`usv_jax.agents.start_policy.StartPolicyTeacher`) and, at every step, asks the
planner only about the ``boats`` boats nearest a target in sight within ``range_m`` metres
(fewer where fewer are that near): their label is the planner's action.  The other boats
near a target get no label (NaN, which the kickstarting loss leaves out: the base teacher
there would pull towards the behaviour the planner is meant to correct), and boats with no
target that near keep the base teacher's label.  The planner plans afresh each step
(``commit=False``, a receding horizon), so its label is a function of the observation alone,
as a DAgger expert's must be: the boats it labels change from step to step.

The contract is the rollout's teacher contract (``init_carry``, ``act``); the labels are
``[B, A]`` with NaN rows for "no label".
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from usv_jax.agents.colreg_pilot import read_targets


def nearest_target_range(obs, planner) -> jax.Array:
    """[B] range [m] of the nearest target in sight in each ego observation (inf: none)."""

    def one(o):
        seen, rng, *_ = read_targets(o, planner.offset, planner.n_targets, planner.block, planner.range_max, planner.u0)
        return jnp.min(jnp.where(seen, rng, jnp.inf))

    return jax.vmap(one)(obs)


def label_mask(near_range, boats: int, range_m: float):
    """(indices [boats] of the boats the planner labels, whether each index is a real pick,
    and [B] whether a boat is near a target at all): the ``boats`` nearest within ``range_m``."""
    near = near_range < range_m
    _, idx = jax.lax.top_k(jnp.where(near, -near_range, -jnp.inf), boats)
    return idx, near[idx], near


class NearTargetPlanner:
    """``base``'s labels, the planner's on the ``boats`` boats nearest a target within
    ``range_m`` [m], and no label (NaN) on the other boats that near (module docstring)."""

    def __init__(self, base, planner, boats: int, range_m: float):
        if getattr(planner, "commit", False):
            raise ValueError("NearTargetPlanner needs a planner with commit=False (its labels must not carry state)")
        self.base, self.planner, self.boats, self.range_m = base, planner, int(boats), float(range_m)

    def init_carry(self, n: int):
        return self.base.init_carry(n)

    def act(self, params, carry, obs, reset, env_state=None):
        carry, label = self.base.act(params, carry, obs, reset, env_state)
        idx, picked, near = label_mask(nearest_target_range(obs, self.planner), self.boats, self.range_m)
        k = self.boats
        _, planned = self.planner.act(None, self.planner.init_carry(k), obs[idx], jnp.ones((k,), bool))
        label = jnp.where(near[:, None], jnp.nan, label)
        label = label.at[idx].set(jnp.where(picked[:, None], planned.astype(label.dtype), label[idx]))
        return carry, label
