"""A kickstarting teacher whose labels near a target vessel are the planning pilot's.

The planner (:class:`usv_jax.agents.colreg_planner.ColregPlanner`) stands on and times its
extremis turn where the learned students do not, but it labels only about 67 boat-steps a
second on a 2-core AMD EPYC (``experiments/bench_teachers.py``; a search over some 2,300
whole manoeuvres each), far too few to label every step of a rollout.  The steps that
decide Rule 17 are few: those within some tens of metres of a target.
:class:`NearTargetPlanner` wraps another teacher (``base``, e.g. the run's frozen start,
:class:`usv_jax.agents.start_policy.StartPolicyTeacher`) and, at every step, asks the
planner only about ``boats`` of the boats with a target in sight within ``range_m`` metres
(fewer where fewer are that near): their label is the planner's action.  ``pick="nearest"``
asks about the boats nearest their target; with many boats near targets those are mostly
boats already in extremis or past it, so ``pick="random"`` draws the boats uniformly among
those near a target, each step afresh (from per-boat keys in the teacher's carry), and the
labels cover the whole approach.  The other boats near a target get no label (NaN, which
the kickstarting loss leaves out: the base teacher there would pull towards the behaviour
the planner is meant to correct), and boats with no target that near keep the base
teacher's label.  The planner plans afresh each step (``commit=False``, a receding
horizon), so its label is a function of the observation alone, as a DAgger expert's must
be: the boats it labels change from step to step.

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


PICKS = ("nearest", "random")


def label_mask(near_range, boats: int, range_m: float, priority=None):
    """(indices [boats] of the boats the planner labels, whether each index is a real pick,
    and [B] whether a boat is near a target at all): of the boats within ``range_m``, the
    ``boats`` nearest, or with ``priority`` [B] those of highest priority."""
    near = near_range < range_m
    score = -near_range if priority is None else priority
    _, idx = jax.lax.top_k(jnp.where(near, score, -jnp.inf), boats)
    return idx, near[idx], near


class NearTargetPlanner:
    """``base``'s labels, the planner's on ``boats`` boats with a target within ``range_m``
    [m] (the nearest, or drawn at random: ``pick``), and no label (NaN) on the other boats
    that near (module docstring)."""

    def __init__(self, base, planner, boats: int, range_m: float, pick: str = "nearest"):
        if getattr(planner, "commit", False):
            raise ValueError("NearTargetPlanner needs a planner with commit=False (its labels must not carry state)")
        if pick not in PICKS:
            raise ValueError(f"NearTargetPlanner.pick={pick!r} is invalid: choose one of {PICKS}")
        self.base, self.planner, self.boats, self.range_m, self.pick = base, planner, int(boats), float(range_m), pick

    def init_carry(self, n: int):
        if self.pick == "nearest":
            return self.base.init_carry(n)
        return self.base.init_carry(n), jax.random.split(jax.random.key(0), n)

    def act(self, params, carry, obs, reset, env_state=None):
        priority = None
        if self.pick == "random":
            carry, keys = carry
            keys, draw = jnp.moveaxis(jax.vmap(jax.random.split)(keys), 1, 0)
            priority = jax.vmap(jax.random.uniform)(draw)
        carry, label = self.base.act(params, carry, obs, reset, env_state)
        if self.pick == "random":
            carry = (carry, keys)
        idx, picked, near = label_mask(nearest_target_range(obs, self.planner), self.boats, self.range_m, priority)
        k = self.boats
        _, planned = self.planner.act(None, self.planner.init_carry(k), obs[idx], jnp.ones((k,), bool))
        label = jnp.where(near[:, None], jnp.nan, label)
        label = label.at[idx].set(jnp.where(picked[:, None], planned.astype(label.dtype), label[idx]))
        return carry, label
