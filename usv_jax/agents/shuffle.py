"""Minibatch shuffles: ``jax.random.permutation(key, n)``, the same permutation bit for bit,
in a third of its time on XLA:CPU.

``jax.random.permutation`` shuffles ``arange(n)`` by rounds of stable sorts keyed by fresh
32-bit random words (two rounds for the 8,192-32,768 steps of a PPO batch).  Each round
is a key-value sort, which XLA:CPU runs through a generic comparator: 9 ms for 32,768
elements on a 2-core EPYC, against 1.5 ms for sorting the same number of plain uint32
values, which it runs on a fast path (``experiments/bench_shuffle.py``).  So here each
round's stable argsort is built from plain-value sorts alone, as an LSD radix sort: each
pass packs one digit of the key above the element's current position into one uint32
(``digit << position_bits | position``) and sorts those values; the position makes the pass
stable, and what comes out of the low bits is the order.  With ``position_bits = ceil(log2
n)`` a digit has ``32 - position_bits`` bits, so two passes cover a 32-bit key up to
``n = 2**16`` (three up to ``2**21``).  The rounds, their keys and the order of ties are
jax's, so the result equals ``jax.random.permutation(key, n)`` exactly (tested), and what
a seed learns does not change.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

_KEY_BITS = 32


def num_rounds(n: int) -> int:
    """The number of sort rounds ``jax.random.permutation`` uses for ``n`` elements (its
    heuristic for keys that are distinct with high probability)."""
    return int(np.ceil(3 * np.log(max(1, n)) / np.log(np.iinfo(np.uint32).max)))


def stable_argsort_u32(keys: jax.Array) -> jax.Array:
    """The stable argsort of uint32 ``keys`` [n] (ties in index order), by plain-value sorts."""
    n = keys.shape[0]
    position_bits = max(1, (n - 1).bit_length())
    digit_bits = _KEY_BITS - position_bits
    positions = jnp.arange(n, dtype=jnp.uint32)
    order = jnp.arange(n, dtype=jnp.int32)
    for shift in range(0, _KEY_BITS, digit_bits):
        digit = (keys[order] >> shift) & jnp.uint32((1 << digit_bits) - 1)
        packed = jnp.sort((digit << position_bits) | positions)
        order = order[(packed & jnp.uint32((1 << position_bits) - 1)).astype(jnp.int32)]
    return order


def permutation(key: jax.Array, n: int) -> jax.Array:
    """A random permutation of ``arange(n)`` [n] int32, equal to ``jax.random.permutation(key, n)``."""
    if not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"permutation n={n!r} is invalid: a Python integer >= 0")
    n = int(n)
    if n > 2**24:  # more than 4 passes a round: leave it to jax
        return jax.random.permutation(key, n)
    perm = jnp.arange(n, dtype=jnp.int32)
    for _ in range(num_rounds(n)):
        key, sub = jax.random.split(key)
        perm = perm[stable_argsort_u32(jax.random.bits(sub, (n,), jnp.uint32))]
    return perm
