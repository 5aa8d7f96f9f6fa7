"""The batch half of the env API, shared by every env with per-boat ``reset`` and ``step``."""

from __future__ import annotations

import jax


class BatchAPI:
    """``reset_batch`` and ``step_batch`` from ``reset(key, params)`` and
    ``step(key, state, action, params)``: one key split per boat, ``params`` shared."""

    def reset_batch(self, key, num_boats: int, params=None):
        """``reset`` for ``num_boats`` boats sharing ``params``, one key split per boat."""
        return jax.vmap(self.reset, in_axes=(0, None))(jax.random.split(key, num_boats), params)

    def step_batch(self, key, state, actions, params=None):
        """``step`` for a batch (leading axis of ``actions``) sharing ``params``.  For
        per-boat params, ``jax.vmap(env.step)`` directly."""
        keys = jax.random.split(key, actions.shape[0])
        return jax.vmap(self.step, in_axes=(0, 0, 0, None))(keys, state, actions, params)

    def time_limit(self, params=None) -> int | None:
        """The fewest steps from an episode's start to a time-out (``truncated``), when it
        is known at trace time; ``None`` if not.  Rollouts size their buffer of pending
        time-out observations by it (a boat times out at most once per that many steps)."""
        return None
