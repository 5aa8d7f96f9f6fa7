"""Soft Actor-Critic (Haarnoja et al. 2018) with vectorised boats: the whole algorithm.

What it uses from where: :mod:`usv_jax.agents.networks` (``SACActor``, ``TwinCritic``),
:mod:`usv_jax.agents.rollout` (the per-step episode statistics) and
:mod:`usv_jax.agents.common` (the Algorithm contract); the replay buffer is here.

- Twin critics as one ``nn.vmap``-ped ensemble (:class:`TwinCritic`), Polyak-averaged
  target parameters kept in the train state, the learned temperature as ``log_alpha``
  with target entropy -|A| by default.
- A pytree circular replay buffer of ``buffer_size`` transitions (rounded down to a
  multiple of ``num_boats``), written one batched env step at a time and sampled with
  ``randint``.
- Each iteration runs ``rollout_len`` batched env steps (actions uniform at random until
  ``learning_starts`` transitions are stored), then ``grad_steps`` gradient steps of
  ``batch_size`` in a ``fori_loop``.  The replay ratio (gradient samples per collected
  transition) is ``grad_steps * batch_size / (num_boats * rollout_len)``.
- Time-outs bootstrap: the buffer stores the observation the episode ended in
  (``final_obs``) as next observation and ``terminated`` (not ``done``) as the mask, so
  the target of a truncated step is r + gamma (min Q - alpha log pi)(s_final).
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import optax
from flax import struct

from usv_jax import _validation as V
from usv_jax.agents.common import Algorithm, UpdateBudget, leaf, static
from usv_jax.agents.networks import SACActor, TwinCritic
from usv_jax.agents.rollout import episode_means, step_stats

_OWNER = "SACConfig"


@struct.dataclass
class SACConfig(UpdateBudget):
    """SAC hyperparameters; the defaults are the ``sac`` preset."""

    num_boats: int = static(128, "parallel boats per seed")
    rollout_len: int = static(4, "batched env steps per iteration")
    grad_steps: int = static(8, "gradient steps per iteration")
    batch_size: int = static(512, "transitions per gradient step")
    buffer_size: int = static(200_000, "replay capacity (rounded down to a multiple of num_boats)")
    learning_starts: int = static(10_000, "transitions stored (uniform random actions) before learning")
    total_steps: int = static(1_000_000, "environment steps per seed, all boats counted")
    hidden: Sequence[int] = static((128, 128, 128), "hidden layers of the actor and the critics")
    lr: float = leaf(3e-4, "Adam learning rate (actor, critics, temperature)")
    gamma: float = leaf(0.99, "discount")
    tau: float = leaf(0.005, "Polyak rate of the target critics")
    init_alpha: float = leaf(0.1, "initial temperature")
    target_entropy: float | None = leaf(None, "None: -action_size")
    reward_scale: float = leaf(0.01, "multiplies env rewards before learning")
    max_grad_norm: float = leaf(10.0, "global gradient-norm clip")

    def __post_init__(self):
        V.integers(_OWNER, self, ("num_boats", "rollout_len", "grad_steps", "batch_size", "buffer_size", "total_steps"))
        V.integers(_OWNER, self, ("learning_starts",), minimum=0)
        if self.buffer_size < self.num_boats:
            raise ValueError(
                f"{_OWNER}.buffer_size={self.buffer_size} is invalid: must hold at least "
                f"num_boats={self.num_boats} transitions"
            )
        self._check_budget(_OWNER)
        for name in ("lr", "init_alpha", "reward_scale", "max_grad_norm"):
            V.positive(_OWNER, name, getattr(self, name))
        V.in_range(_OWNER, "gamma", self.gamma, 0.0, 1.0)
        V.in_range(_OWNER, "tau", self.tau, 0.0, 1.0)

    @property
    def capacity(self) -> int:
        return (self.buffer_size // self.num_boats) * self.num_boats


@struct.dataclass
class ReplayBuffer:
    obs: jax.Array  # [N, D]
    action: jax.Array  # [N, A]
    reward: jax.Array  # [N]
    next_obs: jax.Array  # [N, D]
    terminated: jax.Array  # [N]
    position: jax.Array  # [] int32 next write index
    size: jax.Array  # [] int32 transitions stored

    @classmethod
    def create(cls, capacity: int, obs_size: int, action_size: int):
        z = lambda *s: jnp.zeros((capacity, *s))  # noqa: E731
        return cls(z(obs_size), z(action_size), z(), z(obs_size), z(), jnp.int32(0), jnp.int32(0))

    def add(self, obs, action, reward, next_obs, terminated):
        """Write one batch of transitions (leading axis) at ``position``; the capacity is a
        multiple of the batch, so a write never wraps mid-batch."""
        n, cap = obs.shape[0], self.obs.shape[0]
        put = lambda buf, x: jax.lax.dynamic_update_slice_in_dim(buf, x.astype(buf.dtype), self.position, 0)  # noqa: E731
        return self.replace(
            obs=put(self.obs, obs),
            action=put(self.action, action),
            reward=put(self.reward, reward),
            next_obs=put(self.next_obs, next_obs),
            terminated=put(self.terminated, terminated),
            position=(self.position + n) % cap,
            size=jnp.minimum(self.size + n, cap),
        )

    def sample(self, key, batch_size: int):
        idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(self.size, 1))
        return jax.tree.map(lambda x: x[idx], (self.obs, self.action, self.reward, self.next_obs, self.terminated))


@struct.dataclass
class SACState:
    actor_params: dict
    critic_params: dict
    target_critic_params: dict
    log_alpha: jax.Array
    actor_opt: object
    critic_opt: object
    alpha_opt: object
    buffer: ReplayBuffer
    env_state: object
    obs: jax.Array
    key: jax.Array
    update: jax.Array
    env_steps: jax.Array


def make_algorithm(cfg: SACConfig, env, env_params) -> Algorithm:
    A, D, B = env.action_size, env.observation_size, cfg.num_boats
    actor, critic = SACActor(A, tuple(cfg.hidden)), TwinCritic(tuple(cfg.hidden))
    target_entropy = -float(A) if cfg.target_entropy is None else cfg.target_entropy

    # One transformation; the actor, the critics and the temperature each keep their own state.
    tx = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.lr))

    def init(key) -> SACState:
        k_a, k_c, k_env, k_next = jax.random.split(key, 4)
        dummy_o, dummy_a = jnp.zeros((1, D)), jnp.zeros((1, A))
        ap = actor.init(k_a, dummy_o)
        cp = critic.init(k_c, dummy_o, dummy_a)
        log_alpha = jnp.log(jnp.asarray(cfg.init_alpha, jnp.float32))
        obs, env_state = env.reset_batch(k_env, B, env_params)
        return SACState(
            ap,
            cp,
            cp,
            log_alpha,
            tx.init(ap),
            tx.init(cp),
            tx.init(log_alpha),
            ReplayBuffer.create(cfg.capacity, D, A),
            env_state,
            obs,
            k_next,
            jnp.int32(0),
            jnp.int32(0),
        )

    def collect_step(carry, _):
        state = carry
        key, k_act, k_rand, k_env = jax.random.split(state.key, 4)
        policy_action, _ = actor.apply(state.actor_params, state.obs).sample_and_log_prob(k_act)
        random_action = jax.random.uniform(k_rand, (B, A), minval=-1.0, maxval=1.0)
        warm = state.buffer.size < cfg.learning_starts
        action = jnp.where(warm, random_action, policy_action)
        obs, env_state, reward, terminated, _, info = env.step_batch(k_env, state.env_state, action, env_params)
        buffer = state.buffer.add(state.obs, action, reward * cfg.reward_scale, info["final_obs"], terminated)
        state = state.replace(buffer=buffer, env_state=env_state, obs=obs, key=key)
        return state, step_stats(info)

    def critic_loss(cp, state, batch, key):
        obs, action, reward, next_obs, terminated = batch
        alpha = jnp.exp(state.log_alpha)
        next_action, next_logp = actor.apply(state.actor_params, next_obs).sample_and_log_prob(key)
        q_next = jnp.min(critic.apply(state.target_critic_params, next_obs, next_action), axis=0)
        target = reward + cfg.gamma * (1.0 - terminated) * (q_next - alpha * next_logp)
        q = critic.apply(cp, obs, action)
        return 0.5 * jnp.mean(jnp.sum((q - jax.lax.stop_gradient(target)) ** 2, axis=0)), jnp.mean(q)

    def actor_loss(ap, state, obs, key):
        alpha = jnp.exp(state.log_alpha)
        action, logp = actor.apply(ap, obs).sample_and_log_prob(key)
        q = jnp.min(critic.apply(state.critic_params, obs, action), axis=0)
        return jnp.mean(alpha * logp - q), -jnp.mean(logp)

    def grad_step(i, carry):
        state, acc = carry
        key, k_s, k_c, k_a = jax.random.split(state.key, 4)
        batch = state.buffer.sample(k_s, cfg.batch_size)
        (lc, q_mean), gc = jax.value_and_grad(critic_loss, has_aux=True)(state.critic_params, state, batch, k_c)
        upd, critic_opt = tx.update(gc, state.critic_opt, state.critic_params)
        critic_params = optax.apply_updates(state.critic_params, upd)
        state = state.replace(critic_params=critic_params, critic_opt=critic_opt)
        (la, entropy), ga = jax.value_and_grad(actor_loss, has_aux=True)(state.actor_params, state, batch[0], k_a)
        upd, actor_opt = tx.update(ga, state.actor_opt, state.actor_params)
        actor_params = optax.apply_updates(state.actor_params, upd)
        alpha_grad = jax.grad(lambda la_: -la_ * jax.lax.stop_gradient(target_entropy - entropy))(state.log_alpha)
        upd, alpha_opt = tx.update(alpha_grad, state.alpha_opt, state.log_alpha)
        log_alpha = optax.apply_updates(state.log_alpha, upd)
        target = optax.incremental_update(critic_params, state.target_critic_params, cfg.tau)
        state = state.replace(
            actor_params=actor_params,
            actor_opt=actor_opt,
            log_alpha=log_alpha,
            alpha_opt=alpha_opt,
            target_critic_params=target,
            key=key,
        )
        acc = jax.tree.map(
            lambda a, x: a + x / cfg.grad_steps,
            acc,
            {"critic_loss": lc, "actor_loss": la, "entropy": entropy, "q_mean": q_mean},
        )
        return state, acc

    def update(state: SACState):
        state, stats = jax.lax.scan(collect_step, state, None, cfg.rollout_len)
        zero = {k: jnp.float32(0.0) for k in ("critic_loss", "actor_loss", "entropy", "q_mean")}
        ready = state.buffer.size >= jnp.maximum(cfg.learning_starts, cfg.batch_size)
        state, losses = jax.lax.cond(
            ready, lambda s: jax.lax.fori_loop(0, cfg.grad_steps, grad_step, (s, zero)), lambda s: (s, zero), state
        )
        env_steps = state.env_steps + B * cfg.rollout_len
        state = state.replace(update=state.update + 1, env_steps=env_steps)
        metrics = dict(losses, alpha=jnp.exp(state.log_alpha), env_steps=env_steps)
        metrics.update(episode_means(jax.tree.map(jnp.sum, stats)))
        return state, metrics

    def act(actor_params, carry, obs, reset):
        return carry, actor.apply(actor_params, obs).mode()

    return Algorithm(init, update, act, lambda n: None, cfg.num_updates, cfg.steps_per_update, lambda s: s.actor_params)
