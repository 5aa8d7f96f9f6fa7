"""Orbax checkpoints of a whole train state (all seeds) plus host-side metadata.

A checkpoint holds everything needed to resume exactly: parameters, optimiser
states, normalisers, RNG keys, env states and recurrent carries, replay buffers, counters.
Typed PRNG keys are stored as their raw ``key_data`` and re-wrapped on restore.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp


def _is_key(x) -> bool:
    return hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def _to_saveable(tree):
    return jax.tree.map(lambda x: jax.random.key_data(x) if _is_key(x) else x, tree)


def _from_saved(saved, like):
    return jax.tree.map(lambda s, ref: jax.random.wrap_key_data(s) if _is_key(ref) else s, saved, like)


class Checkpointer:
    """Keeps the ``max_to_keep`` latest checkpoints of a run under ``directory``."""

    def __init__(self, directory: str, max_to_keep: int = 2):
        self.manager = ocp.CheckpointManager(
            os.path.abspath(directory), options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True)
        )

    def save(self, step: int, state, meta: dict):
        self.manager.save(
            step,
            args=ocp.args.Composite(state=ocp.args.StandardSave(_to_saveable(state)), meta=ocp.args.JsonSave(meta)),
        )
        self.manager.wait_until_finished()

    def latest_step(self):
        return self.manager.latest_step()

    def restore(self, like, step: int | None = None):
        """(state, meta) of ``step`` (default: latest); ``like`` is a state (or its
        ``jax.eval_shape``) of the same structure."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise FileNotFoundError(f"no checkpoint under {self.manager.directory}")
        abstract = jax.eval_shape(_to_saveable, like)
        out = self.manager.restore(
            step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract), meta=ocp.args.JsonRestore())
        )
        return _from_saved(out["state"], like), out["meta"]

    def close(self):
        self.manager.close()
