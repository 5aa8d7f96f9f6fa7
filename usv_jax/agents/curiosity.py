"""Random Network Distillation (Burda et al. 2019) as an optional intrinsic reward.

A frozen, randomly initialised *target* MLP maps an observation to ``features`` numbers;
a trained *predictor* learns to reproduce them.  The squared prediction error of the next
observation is the novelty bonus: high on observations seen rarely.  As in the paper:

- the bonus is divided by a running standard deviation of its discounted return (a
  :class:`RunningMeanStd` in the train state, so checkpoints carry it);
- it has its own value head and its own discount ``rnd_gamma`` and is *non-episodic*
  (its return runs across episode ends: novelty does not stop when an episode does);
- its advantage is added to the extrinsic advantage with an explicit weight
  ``rnd_weight`` (zero switches curiosity off without changing anything else).
"""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from usv_jax.agents.networks import MLP
from usv_jax.agents.normalization import RunningMeanStd


class RNDNet(nn.Module):
    features: int = 64
    hidden: tuple = (128, 128)

    @nn.compact
    def __call__(self, obs):
        return MLP(self.hidden, self.features, 1.0, activation="relu")(obs)


@struct.dataclass
class RNDState:
    target_params: dict
    return_rms: RunningMeanStd
    running_return: jnp.ndarray  # [B] per-boat discounted intrinsic return


def init_rnd(key, obs_size: int, num_boats: int, net: RNDNet):
    """(predictor params, RNDState); target and predictor are independent draws."""
    k_t, k_p = jax.random.split(key)
    dummy = jnp.zeros((1, obs_size))
    state = RNDState(net.init(k_t, dummy), RunningMeanStd.create(), jnp.zeros((num_boats,)))
    return net.init(k_p, dummy), state


def target_features(net: RNDNet, target_params, obs):
    """The frozen target's features of ``obs`` [..., features] (no gradient flows into it)."""
    return jax.lax.stop_gradient(net.apply(target_params, obs))


def prediction_error(net: RNDNet, predictor_params, target, obs):
    """Mean squared error per observation [...] of the predictor against the target's
    features ``target`` of ``obs`` (:func:`target_features`: the learner computes them once
    per rollout, since the target never changes, instead of once per minibatch)."""
    return jnp.mean((net.apply(predictor_params, obs) - target) ** 2, axis=-1)


def novelty(net: RNDNet, predictor_params, target_params, obs):
    """Mean squared prediction error per observation [...]."""
    return prediction_error(net, predictor_params, target_features(net, target_params, obs), obs)


def normalise(state: RNDState, raw_bonus, rnd_gamma):
    """Divide a rollout's bonus [T, B] by the running std of its discounted return."""

    def acc(ret, r):
        ret = ret * rnd_gamma + r
        return ret, ret

    running, returns = jax.lax.scan(acc, state.running_return, raw_bonus)
    rms = state.return_rms.update(returns)
    return raw_bonus / rms.std, state.replace(return_rms=rms, running_return=running)
