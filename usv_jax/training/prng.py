"""Typed PRNG keys as raw ``key_data`` and back, for the places that move a train state
as plain arrays: orbax checkpoints, gathers and broadcasts between processes, and host
placement onto another process's devices."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def is_key(x) -> bool:
    """Whether ``x`` is a typed PRNG key array (``jax.random.key``)."""
    return hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def to_data(tree):
    """``tree`` with every typed key replaced by its raw uint32 ``key_data``."""
    return jax.tree.map(lambda x: jax.random.key_data(x) if is_key(x) else x, tree)


def from_data(tree, like):
    """Undo :func:`to_data`: the leaves of ``tree`` where ``like`` holds typed keys are
    wrapped back into keys."""
    return jax.tree.map(lambda x, ref: jax.random.wrap_key_data(jnp.asarray(x)) if is_key(ref) else x, tree, like)
