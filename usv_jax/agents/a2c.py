"""A2C: the synchronous advantage actor-critic (Mnih et al. 2016), the whole algorithm.

One update collects ``rollout_len`` steps of every boat, computes advantages, and takes a
single gradient step of the vanilla policy-gradient loss -A log pi plus the value loss on
the whole batch: no ratio, no clipping, no epochs or minibatches, as in SB3's A2C.

The preset is A2C as its users know it (SB3 / rl-zoo): few boats (32) x 8-step rollouts,
so 2M env steps make 7,812 updates (rl-zoo's continuous-control A2C makes 10^4-10^5),
RMSprop at 7e-4 (decay 0.99, eps 1e-5), n-step returns (``gae_lambda=1``), no advantage
normalisation, grad clip 0.5.  Many seeds are vmapped to keep the machine busy, rather
than many boats per seed, which would leave A2C a few hundred updates.

What it uses from where:

- :mod:`usv_jax.agents.networks`: the actor-critics behind the
  :class:`~usv_jax.agents.networks.Policy` interface (MLP by default);
- :mod:`usv_jax.agents.rollout`: ``collect`` (time-outs bootstrapped from ``final_obs``)
  and ``gae`` (``gae_lambda=1``: n-step returns), shared with PPO;
- :mod:`usv_jax.agents.common`: the Algorithm contract and the clipped optimisers.
"""

from __future__ import annotations

from collections.abc import Sequence

import chex
import jax
import jax.numpy as jnp
import optax
from flax import struct

from usv_jax import _validation as V
from usv_jax.agents.common import OPTIMIZERS, Algorithm, UpdateBudget, clipped_optimizer, leaf, static
from usv_jax.agents.networks import NETWORKS, build_actor_critic, policy_of
from usv_jax.agents.rollout import RolloutState, collect, episode_means, gae, init_rollout

_OWNER = "A2CConfig"


@struct.dataclass
class A2CConfig(UpdateBudget):
    """A2C hyperparameters; the defaults are the ``a2c`` preset."""

    num_boats: int = static(32, "parallel boats per seed")
    rollout_len: int = static(8, "env steps per boat per update (n of the n-step return)")
    total_steps: int = static(2_000_000, "environment steps per seed, all boats counted")
    network: str = static("mlp", "mlp, lstm or stack")
    frame_stack: int = static(4, "observations the 'stack' network sees")
    hidden: Sequence[int] = static((128, 128, 128), "hidden layers of the actor and critic MLPs")
    lstm_size: int = static(128, "LSTM cell width")
    embed: int = static(64, "tanh input layer before the LSTM (0: none)")
    optimizer: str = static("rmsprop", "rmsprop (the original A2C's and SB3's) or adam")
    anneal_lr: bool = static(False, "decay the learning rate linearly to 0 over the run")
    normalize_advantage: bool = static(False, "normalise advantages per update")
    lr: float = leaf(7e-4, "learning rate")
    gamma: float = leaf(0.99, "discount")
    gae_lambda: float = leaf(1.0, "GAE lambda (1: n-step returns)")
    ent_coef: float = leaf(0.0, "entropy bonus weight")
    vf_coef: float = leaf(0.5, "value loss weight")
    max_grad_norm: float = leaf(0.5, "global gradient-norm clip")
    reward_scale: float = leaf(0.01, "multiplies env rewards before learning")

    def __post_init__(self):
        V.integers(_OWNER, self, ("num_boats", "rollout_len", "total_steps", "lstm_size", "frame_stack"))
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"{_OWNER}.optimizer={self.optimizer!r} is invalid: choose one of {OPTIMIZERS}")
        if self.network not in NETWORKS:
            raise ValueError(f"{_OWNER}.network={self.network!r} is invalid: choose one of {NETWORKS}")
        self._check_budget(_OWNER)
        for name in ("lr", "max_grad_norm", "reward_scale"):
            V.positive(_OWNER, name, getattr(self, name))
        for name in ("gamma", "gae_lambda"):
            V.in_range(_OWNER, name, getattr(self, name), 0.0, 1.0)
        for name in ("ent_coef", "vf_coef"):
            V.non_negative(_OWNER, name, getattr(self, name))

    # One gradient step on each rollout as it was collected.
    replay_ratio = 1.0
    gradient_steps_per_update = 1


@struct.dataclass
class A2CState:
    params: dict  # actor-critic parameters
    opt_state: object
    rollout: RolloutState
    update: jax.Array  # [] int32
    env_steps: jax.Array  # [] int32


def make_algorithm(cfg: A2CConfig, env, env_params) -> Algorithm:
    obs_size, B, T = env.observation_size, cfg.num_boats, cfg.rollout_len
    policy = policy_of(
        build_actor_critic(
            cfg.network, env.action_size, obs_size, cfg.hidden, 1, cfg.lstm_size, cfg.embed, cfg.frame_stack
        )
    )
    tx = clipped_optimizer(cfg.optimizer, cfg.lr, cfg.max_grad_norm, cfg.num_updates, cfg.anneal_lr)

    def init(key) -> A2CState:
        k_net, _, k_roll = jax.random.split(key, 3)  # the middle key is PPO's RND key: same nets from one seed
        params = policy.init(k_net, obs_size)
        return A2CState(
            params, tx.init(params), init_rollout(env, env_params, policy, k_roll, B), jnp.int32(0), jnp.int32(0)
        )

    def loss_fn(params, batch, start_carry, advantage, target):
        pi, values = policy.sequence(params, start_carry, batch.obs, batch.reset)
        if cfg.normalize_advantage:
            advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
        log_prob = pi.log_prob_raw(batch.raw_action)
        chex.assert_equal_shape([log_prob, advantage, target, values[..., 0]])  # [T, B] each
        policy_loss = -jnp.mean(log_prob * advantage)
        value_loss = 0.5 * jnp.mean((values[..., 0] - target) ** 2)
        entropy = jnp.mean(pi.entropy())
        total = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy
        return total, {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy}

    def update(state: A2CState):
        rollout, batch, last_values, start_carry, stats = collect(
            env, env_params, policy, state.params, state.rollout, T, cfg.reward_scale, cfg.gamma
        )
        advantage, target = gae(
            batch.value[..., 0], last_values[:, 0], batch.reward, batch.done, cfg.gamma, cfg.gae_lambda
        )
        grads, info = jax.grad(loss_fn, has_aux=True)(state.params, batch, start_carry, advantage, target)
        updates, opt_state = tx.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        # Advance the rollout key as PPO does for its minibatch shuffles, so A2C and PPO runs
        # of one seed meet the same sequence of environment draws.
        rollout = rollout.replace(key=jax.random.split(rollout.key)[0])
        env_steps = state.env_steps + B * T
        metrics = dict(info, **episode_means(stats), env_steps=env_steps)
        return A2CState(params, opt_state, rollout, state.update + 1, env_steps), metrics

    def act(params, carry, obs, reset):
        carry, pi, _ = policy.step(params, carry, obs, reset)
        return carry, pi.mode()

    return Algorithm(init, update, act, policy.initial_carry, cfg.num_updates, cfg.steps_per_update, lambda s: s.params)
