"""Running mean and variance (Chan et al. parallel update), a pytree kept in train states."""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct


@struct.dataclass
class RunningMeanStd:
    mean: jnp.ndarray
    var: jnp.ndarray
    count: jnp.ndarray

    @classmethod
    def create(cls, shape=()):
        return cls(jnp.zeros(shape), jnp.ones(shape), jnp.float32(1e-4))

    def update(self, x):
        """Fold in a batch ``x`` whose leading axes are reduced."""
        axes = tuple(range(x.ndim - self.mean.ndim))
        b_mean, b_var, b_count = jnp.mean(x, axes), jnp.var(x, axes), jnp.float32(x.size // max(self.mean.size, 1))
        delta = b_mean - self.mean
        total = self.count + b_count
        mean = self.mean + delta * b_count / total
        m2 = self.var * self.count + b_var * b_count + delta**2 * self.count * b_count / total
        return RunningMeanStd(mean, m2 / total, total)

    @property
    def std(self):
        return jnp.sqrt(self.var + 1e-8)
