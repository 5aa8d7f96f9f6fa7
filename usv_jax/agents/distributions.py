"""Tanh-squashed diagonal Gaussian policy, a thin layer over distrax.

Actions live in [-1, 1]^2; the policy samples a pre-squash ``raw`` action u ~ N(mu, sigma)
and acts with a = tanh(u).  Log-probabilities carry the change-of-variables correction
log pi(a) = log N(u) - sum log(1 - tanh(u)^2), which distrax's ``Tanh`` bijector
computes in the numerically stable form 2 (log 2 - u - softplus(-2u)).

On-policy learners store ``raw`` (not ``a``) so the log-probability of a stored action is
exact and finite even where |a| rounds to 1; ``atanh`` of a stored squashed action would
give inf there.  The entropy bonus uses the entropy of the base Gaussian (the squashed
entropy has no closed form), as Stable-Baselines3 does.
"""

from __future__ import annotations

import distrax
import jax
import jax.numpy as jnp
from flax import struct

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


@struct.dataclass
class SquashedGaussian:
    """pi(a | s) = tanh_# N(mean, exp(log_std)), batched over leading axes of ``mean``.

    A pytree of two same-shaped arrays, so it can be indexed or sliced with ``jax.tree.map``
    like any other network output; build it with :meth:`create`."""

    mean: jax.Array
    log_std: jax.Array  # clipped to [LOG_STD_MIN, LOG_STD_MAX], broadcast to mean's shape

    @classmethod
    def create(cls, mean, log_std):
        return cls(mean, jnp.clip(log_std, LOG_STD_MIN, LOG_STD_MAX) * jnp.ones_like(mean))

    @property
    def base(self):
        return distrax.MultivariateNormalDiag(self.mean, jnp.exp(self.log_std))

    @property
    def dist(self):
        return distrax.Transformed(self.base, distrax.Block(distrax.Tanh(), ndims=1))

    def sample_raw(self, key):
        """(raw, log_prob) with raw the pre-squash sample; act with ``jnp.tanh(raw)``."""
        raw = self.base.sample(seed=key)
        return raw, self.log_prob_raw(raw)

    def log_prob_raw(self, raw):
        """Log-density of the squashed action tanh(raw), with the tanh correction."""
        correction = self.dist.bijector.forward_log_det_jacobian(raw)
        return self.base.log_prob(raw) - correction

    def sample_and_log_prob(self, key):
        """(action in [-1, 1], log_prob): the reparameterised sample SAC differentiates."""
        return self.dist.sample_and_log_prob(seed=key)

    def mode(self):
        """Deterministic action tanh(mean) used for evaluation."""
        return jnp.tanh(self.mean)

    def entropy(self):
        return self.base.entropy()


def squash(raw: jax.Array) -> jax.Array:
    return jnp.tanh(raw)
