"""Networks: the paper's 3 x 128 MLP heads, an LSTM actor-critic and SAC's actor/critics.

- :class:`ActorCritic` (MLP-PPO, A2C): separate actor and critic MLPs (3 x 128, tanh), a
  state-independent log-std, and ``num_values`` critic outputs (2 when RND adds an
  intrinsic value head); no carry.
- :class:`LSTMActorCritic` (LSTM-PPO): an ``OptimizedLSTMCell`` (hidden 128) over time in
  front of the same heads, computed by :func:`usv_jax.agents.lstm.lstm_sequence` (the
  cell's parameters and arithmetic, whole-sequence matmuls and a hand-written backward
  pass; ``fused=False`` scans the flax cell itself).  Inputs are time-major ``[T, B, obs]`` with a
  ``reset [T, B]`` flag that is True where an episode starts at that step; the carry is
  replaced by zeros *inside* the scanned cell (``jnp.where(reset, 0, carry)``), so a
  sequence that spans an episode boundary never leaks memory across it.
- :class:`FrameStackActorCritic`: the MLP actor-critic on the last ``frames`` observations
  (zeros before an episode's first), the memory baseline between MLP and LSTM; its carry
  is the previous frames, reset the same way as the LSTM's.
- :class:`SACActor` and :class:`TwinCritic` (an ``nn.vmap``-ped ensemble of Q MLPs,
  optionally with LayerNorm).
- :func:`policy_of`: the one interface (:class:`Policy`) through which the rollout and the
  losses run any of the actor-critics, with ``carry=None`` for the feed-forward one.

Orthogonal initialisation with small output gains (0.01 for the policy mean, 1 for values)
follows the PPO implementation-details literature.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from usv_jax.agents.distributions import SquashedGaussian
from usv_jax.agents.lstm import lstm_sequence

SQRT2 = float(np.sqrt(2.0))  # the orthogonal-init gain of tanh/relu hidden layers


def _dense(features, scale=SQRT2, name=None):
    return nn.Dense(features, kernel_init=nn.initializers.orthogonal(scale), bias_init=nn.initializers.zeros, name=name)


class ConcatDense(nn.Module):
    """``nn.Dense`` on the concatenation of its inputs (the same ``kernel`` [sum of widths,
    features] and ``bias``, initialised alike), computed as one product per input.  The
    gradient with respect to one input then costs a product with that input's rows of the
    kernel only: SAC's actor loss needs dQ/d(action), 2 columns, where a concatenated input
    makes XLA form all 190 (obs included) and drop 188."""

    features: int
    scale: float = SQRT2

    @nn.compact
    def __call__(self, *inputs):
        widths = [x.shape[-1] for x in inputs]
        kernel = self.param("kernel", nn.initializers.orthogonal(self.scale), (sum(widths), self.features))
        out = self.param("bias", nn.initializers.zeros, (self.features,))
        for x, start in zip(inputs, np.cumsum([0, *widths[:-1]]), strict=True):
            out = out + x @ kernel[start : start + x.shape[-1]]
        return out


class MLP(nn.Module):
    """Hidden layers with tanh, then a linear output of ``out`` features (scaled init)."""

    hidden: Sequence[int] = (128, 128, 128)
    out: int = 1
    out_scale: float = 1.0
    activation: str = "tanh"
    layer_norm: bool = False  # LayerNorm before each hidden activation (SAC's critics)

    @nn.compact
    def __call__(self, x, *more_inputs):
        """``more_inputs`` (e.g. the action of a Q network) join ``x`` in the first layer as
        if concatenated after it (:class:`ConcatDense`; same parameters)."""
        act = getattr(nn, self.activation)
        if more_inputs and not self.hidden:
            x, more_inputs = jnp.concatenate([x, *more_inputs], -1), ()
        for i, h in enumerate(self.hidden):
            # Explicit names: the ConcatDense first layer keeps nn.Dense's parameter path.
            x = (
                ConcatDense(h, name="Dense_0")(x, *more_inputs)
                if i == 0 and more_inputs
                else _dense(h, name=f"Dense_{i}")(x)
            )
            x = act(nn.LayerNorm()(x) if self.layer_norm else x)
        return _dense(self.out, self.out_scale, name=f"Dense_{len(self.hidden)}")(x)


class PolicyValueHeads(nn.Module):
    """Actor mean, log-std and critic value(s) from a feature vector."""

    action_size: int = 2
    hidden: Sequence[int] = (128, 128, 128)
    num_values: int = 1
    log_std_init: float = -0.5  # the exploration noise a run starts with (pre-tanh std e^-0.5 = 0.61)

    @nn.compact
    def __call__(self, x):
        mean = MLP(self.hidden, self.action_size, 0.01, name="actor")(x)
        log_std = self.param("log_std", nn.initializers.constant(self.log_std_init), (self.action_size,))
        values = MLP(self.hidden, self.num_values, 1.0, name="critic")(x)
        return SquashedGaussian.create(mean, log_std), values


class ActorCritic(nn.Module):
    """Feed-forward actor-critic: ``__call__(obs [..., D]) -> (pi, values [..., V])`` over
    any leading axes.  It has no state: :func:`policy_of` gives it ``carry=None``."""

    action_size: int = 2
    hidden: Sequence[int] = (128, 128, 128)
    num_values: int = 1
    log_std_init: float = -0.5  # see PolicyValueHeads

    @nn.compact
    def __call__(self, obs):
        return PolicyValueHeads(self.action_size, self.hidden, self.num_values, self.log_std_init)(obs)


class _ResetLSTM(nn.Module):
    features: int

    @nn.compact
    def __call__(self, carry, inputs):
        x, reset = inputs
        zero = jnp.zeros_like(carry[0])
        carry = tuple(jnp.where(reset[:, None], zero, c) for c in carry)
        carry, y = nn.OptimizedLSTMCell(self.features, name="cell")(carry, x)
        return carry, y


class LSTMActorCritic(nn.Module):
    """LSTM (``lstm_size``) over time, then :class:`PolicyValueHeads`.

    ``__call__(carry, obs [T, B, D], reset [T, B]) -> (carry, pi, values [T, B, V])``.
    An input layer (``embed`` features, tanh) compresses the 188-wide lidar observation
    before the cell, which makes the recurrent matmuls 2x cheaper; ``embed=0`` feeds
    the raw observation.
    """

    action_size: int = 2
    hidden: Sequence[int] = (128, 128, 128)
    num_values: int = 1
    lstm_size: int = 128
    embed: int = 128
    fused: bool = True  # run the cell with usv_jax.agents.lstm (same parameters and results, faster)
    log_std_init: float = -0.5  # see PolicyValueHeads

    @nn.compact
    def __call__(self, carry, obs, reset):
        x = nn.tanh(_dense(self.embed)(obs)) if self.embed else obs
        if self.fused and not self.is_initializing():
            # The parameters the scanned cell below creates, used by the whole-sequence LSTM.
            carry, y = lstm_sequence(self.variables["params"]["lstm"]["cell"], carry, x, reset)
        else:
            scan = nn.scan(_ResetLSTM, variable_broadcast="params", split_rngs={"params": False}, in_axes=0, out_axes=0)
            carry, y = scan(self.lstm_size, name="lstm")(carry, (x, reset))
        pi, values = PolicyValueHeads(self.action_size, self.hidden, self.num_values, self.log_std_init)(y)
        return carry, pi, values

    def initialize_carry(self, batch_size: int):
        z = jnp.zeros((batch_size, self.lstm_size), jnp.float32)
        return (z, z)


class FrameStackActorCritic(nn.Module):
    """``__call__(carry [B, (frames-1) * obs_size], obs [T, B, obs_size], reset [T, B])``:
    the heads see the concatenation of the last ``frames`` observations, oldest first."""

    action_size: int = 2
    hidden: Sequence[int] = (128, 128, 128)
    num_values: int = 1
    frames: int = 4
    obs_size: int = 188
    log_std_init: float = -0.5  # see PolicyValueHeads

    @nn.compact
    def __call__(self, carry, obs, reset):
        def push(previous, inputs):
            o, r = inputs
            stacked = jnp.concatenate([jnp.where(r[:, None], 0.0, previous), o], axis=-1)
            return stacked[:, self.obs_size :], stacked

        carry, stacked = jax.lax.scan(push, carry, (obs, reset))
        pi, values = PolicyValueHeads(self.action_size, self.hidden, self.num_values, self.log_std_init)(stacked)
        return carry, pi, values

    def initialize_carry(self, batch_size: int):
        return jnp.zeros((batch_size, (self.frames - 1) * self.obs_size), jnp.float32)


class SACActor(nn.Module):
    """Squashed Gaussian with state-dependent log-std."""

    action_size: int = 2
    hidden: Sequence[int] = (128, 128, 128)

    @nn.compact
    def __call__(self, obs):
        out = MLP(self.hidden, 2 * self.action_size, 0.01, activation="relu")(obs)
        mean, log_std = jnp.split(out, 2, axis=-1)
        return SquashedGaussian.create(mean, log_std)


class TwinCritic(nn.Module):
    """``num_critics`` independent Q(s, a) MLPs as one vmapped module -> [num_critics, ...].
    ``layer_norm`` normalises every hidden layer, which keeps critics trained at high
    replay ratios from diverging (FastTD3, CrossQ, SimBa)."""

    hidden: Sequence[int] = (128, 128, 128)
    num_critics: int = 2
    layer_norm: bool = False

    @nn.compact
    def __call__(self, obs, action):
        ensemble = nn.vmap(
            MLP,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=None,
            out_axes=0,
            axis_size=self.num_critics,
        )
        q = ensemble(self.hidden, 1, 1.0, "relu", self.layer_norm)(obs, action)
        return q[..., 0]


NETWORKS = ("mlp", "lstm", "stack")


def build_actor_critic(
    kind: str,
    action_size: int,
    obs_size: int,
    hidden: Sequence[int],
    num_values: int = 1,
    lstm_size: int = 128,
    embed: int = 64,
    frame_stack: int = 4,
    log_std_init: float = -0.5,
) -> nn.Module:
    """The actor-critic named ``kind`` (one of :data:`NETWORKS`)."""
    if kind == "lstm":
        return LSTMActorCritic(action_size, tuple(hidden), num_values, lstm_size, embed, log_std_init=log_std_init)
    if kind == "stack":
        return FrameStackActorCritic(
            action_size, tuple(hidden), num_values, frame_stack, obs_size, log_std_init=log_std_init
        )
    return ActorCritic(action_size, tuple(hidden), num_values, log_std_init)


class Policy(NamedTuple):
    """How an algorithm runs an actor-critic, recurrent or not, through one interface.

    - ``init(key, obs_size) -> params``;
    - ``initial_carry(batch) -> carry`` (``None`` for a feed-forward network);
    - ``step(params, carry, obs [B, D], reset [B]) -> (carry, pi, values [B, V])``: one env
      step (``reset`` marks boats whose episode starts at ``obs``);
    - ``sequence(params, carry, obs [T, B, D], reset [T, B]) -> (pi, values [T, B, V])``:
      a rollout re-run from the carry its boats had at its start.
    """

    init: Callable
    initial_carry: Callable
    step: Callable
    sequence: Callable
    recurrent: bool


def policy_of(net: nn.Module) -> Policy:
    """The :class:`Policy` of an :class:`ActorCritic`, :class:`LSTMActorCritic` or
    :class:`FrameStackActorCritic`."""
    if isinstance(net, ActorCritic):
        return Policy(
            init=lambda key, obs_size: net.init(key, jnp.zeros((1, obs_size))),
            initial_carry=lambda batch: None,
            step=lambda params, carry, obs, reset: (None, *net.apply(params, obs)),
            sequence=lambda params, carry, obs, reset: net.apply(params, obs),
            recurrent=False,
        )

    def step(params, carry, obs, reset):  # a sequence of one step
        carry, pi, values = net.apply(params, carry, obs[None], reset[None])
        return carry, jax.tree.map(lambda x: x[0], pi), values[0]

    return Policy(
        init=lambda key, obs_size: net.init(
            key, net.initialize_carry(1), jnp.zeros((1, 1, obs_size)), jnp.zeros((1, 1), bool)
        ),
        initial_carry=net.initialize_carry,
        step=step,
        sequence=lambda params, carry, obs, reset: net.apply(params, carry, obs, reset)[1:],
        recurrent=True,
    )
