"""What every algorithm provides, and the pure ``train(key)`` built from it.

An algorithm is a set of pure functions over its own train-state pytree:

- ``init(key) -> state``;
- ``update(state) -> (state, metrics)``: one iteration (collect + learn), metrics are
  scalars reduced on the device;
- ``act(params, carry, obs [B, D], reset [B]) -> (carry, action [B, A])``: the
  deterministic policy used for evaluation, with ``init_carry(batch)`` (``None`` for
  policies without memory);
- ``num_updates`` and ``steps_per_update`` (environment steps, all boats counted).

``make_train`` scans ``update`` ``num_updates`` times, PureJaxRL-style, so
``jax.jit(jax.vmap(train))(keys)`` trains many seeds in one program.  The host loop in
:mod:`usv_jax.training.loop` runs the same ``update`` in jitted chunks instead, to log,
evaluate and checkpoint between them; both give the same numbers.

Config fields are declared with :func:`static` (fixes shapes or code paths; not a pytree
leaf) or :func:`leaf` (a number that can be ``vmap``ped); both carry a one-line ``help``
that the command line shows.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct


class Algorithm(NamedTuple):
    init: Callable
    update: Callable
    act: Callable
    init_carry: Callable
    num_updates: int
    steps_per_update: int
    params_of: Callable  # state -> policy params used by ``act``


def static(default, help: str = ""):
    """A config field that is not a pytree leaf (a size, a flag, a name)."""
    return struct.field(pytree_node=False, default=default, metadata={"help": help})


def leaf(default, help: str = ""):
    """A numeric config field that is a pytree leaf (vmappable)."""
    return struct.field(pytree_node=True, default=default, metadata={"help": help})


class UpdateBudget:
    """Mixin for algorithm configs with ``num_boats``, ``rollout_len`` and ``total_steps``."""

    @property
    def steps_per_update(self) -> int:
        return self.num_boats * self.rollout_len

    @property
    def num_updates(self) -> int:
        return self.total_steps // self.steps_per_update

    def _check_budget(self, owner: str):
        if self.total_steps >= 2**31:  # env-step counters and schedules are int32 on the device
            raise ValueError(f"{owner}.total_steps={self.total_steps} is invalid: must be below 2**31 = {2**31}")
        if self.total_steps < self.steps_per_update:
            raise ValueError(
                f"{owner}.total_steps={self.total_steps} is invalid: must be at least "
                f"num_boats * rollout_len = {self.steps_per_update}"
            )


def make_train(algo: Algorithm, num_updates: int | None = None):
    """Pure ``train(key) -> (final state, metrics stacked over updates)``."""
    n = algo.num_updates if num_updates is None else num_updates

    def train(key):
        return run_updates(algo, algo.init(key), n)

    return train


def run_updates(algo: Algorithm, state, n: int):
    """``n`` updates from ``state`` in one scan (the host loop's jitted chunk)."""
    return jax.lax.scan(lambda s, _: algo.update(s), state, None, n)


OPTIMIZERS = ("adam", "rmsprop")


def clipped_optimizer(
    name: str, lr, max_grad_norm, total_updates: int | None = None, anneal: bool = False, raveled: bool = True
):
    """``name`` (Adam, or RMSprop as in A2C and SB3: decay 0.99, eps 1e-5 outside the
    square root like PyTorch's) behind global grad-norm clipping, with an optional linear
    decay to 0 of the learning rate over ``total_updates`` optimiser steps; on the raveled
    parameters (:func:`flat`) unless ``raveled`` is False."""
    schedule = optax.linear_schedule(lr, 0.0, total_updates) if anneal and total_updates else lr
    if name == "adam":
        base = optax.adam(schedule, eps=1e-5)
    elif name == "rmsprop":
        base = optax.rmsprop(schedule, decay=0.99, eps=1e-5, eps_in_sqrt=False)
    else:
        raise ValueError(f"optimizer={name!r} is invalid: choose one of {OPTIMIZERS}")
    tx = optax.chain(optax.clip_by_global_norm(max_grad_norm), base)
    return flat(tx) if raveled else tx


def flat(tx: optax.GradientTransformation) -> optax.GradientTransformation:
    """``tx`` on all parameters raveled into one vector (``optax.flatten``): the same
    update to float rounding (the global norm sums the leaves in another order), but XLA
    runs the norm, the clip and Adam as a few loops over one array instead of a few per
    leaf; on a 2-core CPU those small per-leaf loops were what made our PPO's gradient step
    slower than rejax's (``experiments/PERFORMANCE.md``).  The optimiser state holds
    vectors, not trees like the parameters'."""
    return optax.flatten(tx)


def adam(lr, max_grad_norm, total_updates: int | None = None, anneal: bool = False, raveled: bool = True):
    """Adam behind global grad-norm clipping (see :func:`clipped_optimizer`)."""
    return clipped_optimizer("adam", lr, max_grad_norm, total_updates, anneal, raveled)


def greedy_returns(algo: Algorithm, policy_params, env, env_params, key, num_episodes: int, episode_steps: int):
    """Undiscounted return of the first episode of each of ``num_episodes`` boats under
    ``algo.act`` (the deterministic policy), for envs whose episodes last at most
    ``episode_steps`` steps (the standard tasks' fixed horizons).  Returns [num_episodes];
    a boat whose episode has not ended by then counts the reward it collected."""
    k_reset, k_run = jax.random.split(key)
    obs, state = env.reset_batch(k_reset, num_episodes, env_params)
    reset = jnp.ones((num_episodes,), bool)

    def step(carry, k):
        state, obs, reset, rnn, alive, total = carry
        rnn, action = algo.act(policy_params, rnn, obs, reset)
        obs, state, reward, _, _, info = env.step_batch(k, state, action, env_params)
        total = total + jnp.where(alive, reward, 0.0)
        done = info["done"]
        return (state, obs, done, rnn, alive & ~done, total), None

    init = (state, obs, reset, algo.init_carry(num_episodes), reset, jnp.zeros((num_episodes,)))
    (*_, total), _ = jax.lax.scan(step, init, jax.random.split(k_run, episode_steps))
    return total
