"""Soft Actor-Critic (Haarnoja et al. 2018) for many boats: the whole algorithm.

What it uses from where: :mod:`usv_jax.agents.networks` (``SACActor``, ``TwinCritic``),
:mod:`usv_jax.agents.rollout` (the per-step episode statistics) and
:mod:`usv_jax.agents.common` (the Algorithm contract); the replay buffer is here.

The recipe is the massively-parallel off-policy one, not SB3's single-env SAC: PQL's SAC
baseline (Li et al. 2023, "Parallel Q-Learning", ``Improbable-AI/pql``: 3-step returns,
tau 0.05, a fast temperature optimiser, time-out handling) and the MuJoCo Playground SAC
configs (Zakka et al. 2025: 128 envs, batch 512, 8 updates per step, LayerNorm critics).

- Each iteration takes ``rollout_len`` batched env steps (default 1; uniform random
  actions until ``learning_starts`` transitions are stored) and then ``grad_steps``
  gradient steps of ``batch_size`` transitions.  The replay ratio (transitions sampled
  per transition collected) is ``grad_steps * batch_size / (num_boats * rollout_len)``,
  8 in the preset (1 x 1024 / 128).  Its cost: one gradient step of the critic, the
  actor and the temperature per 128 env steps, 14.3 MFLOP per env step with the 3 x 128
  networks and 188 inputs (XLA's cost analysis of one update; its loops run once), about
  5x the LSTM-PPO preset's 2.9.
- Twin Q critics with LayerNorm (one ``nn.vmap``-ped ensemble), Polyak-averaged targets
  with ``tau`` 0.02: 2M env steps give 15,600 gradient steps, N x tau = 312 target
  refreshes.
- The temperature has its own Adam (``alpha_lr``) and is scaled to the reward: rewards
  are multiplied by ``reward_scale`` = 0.1, so a step pays about 0.06 (0.65 raw, median
  over a straight run) and the goal 10; ``init_alpha`` = 0.005 makes alpha x entropy
  (at most 1.39 nats for two squashed actions) about 0.007 at the start, a tenth of a
  step's reward.  Target entropy -|A|.
- ``n_step``-step returns, time-out correct: the buffer is laid out [rows, boats] in the
  order it was written, so a sampled (row, boat) reads the same boat's next ``n_step - 1``
  rows.  The target sums gamma^j r_j up to the first end of the episode; a time-out
  (truncation) bootstraps from the observation the episode ended in (``final_obs``),
  a termination does not bootstrap, and otherwise the target bootstraps from the n-th
  next observation with gamma^n.  As in PQL, the entropy bonus enters only at the
  bootstrap state.
- Metrics per iteration: the losses, ``alpha``, ``entropy``, mean ``q_mean``,
  ``grad_steps`` so far and the ``replay_ratio``.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import optax
from flax import struct

from usv_jax import _validation as V
from usv_jax.agents.common import Algorithm, UpdateBudget, flat, leaf, static
from usv_jax.agents.networks import SACActor, TwinCritic
from usv_jax.agents.rollout import episode_means, step_stats

_OWNER = "SACConfig"


@struct.dataclass
class SACConfig(UpdateBudget):
    """SAC hyperparameters; the defaults are the ``sac`` preset (the module docstring says
    where each comes from)."""

    num_boats: int = static(128, "parallel boats per seed")
    rollout_len: int = static(1, "batched env steps per iteration")
    grad_steps: int = static(1, "gradient steps per iteration")
    batch_size: int = static(1024, "transitions per gradient step")
    buffer_size: int = static(262_144, "replay capacity (rounded down to a multiple of num_boats)")
    learning_starts: int = static(10_240, "transitions stored (uniform random actions) before learning")
    n_step: int = static(3, "steps of reward summed before bootstrapping (1: one-step TD)")
    total_steps: int = static(2_000_000, "environment steps per seed, all boats counted")
    hidden: Sequence[int] = static((128, 128, 128), "hidden layers of the actor and the critics")
    critic_layer_norm: bool = static(True, "LayerNorm in every hidden layer of the critics")
    lr: float = leaf(3e-4, "Adam learning rate of the actor and the critics")
    alpha_lr: float = leaf(3e-3, "Adam learning rate of log alpha")
    gamma: float = leaf(0.99, "discount")
    tau: float = leaf(0.02, "Polyak rate of the target critics")
    init_alpha: float = leaf(0.005, "initial temperature")
    target_entropy: float | None = leaf(None, "None: -action_size")
    reward_scale: float = leaf(0.1, "multiplies env rewards before learning")
    max_grad_norm: float = leaf(10.0, "global gradient-norm clip")

    def __post_init__(self):
        sizes = ("num_boats", "rollout_len", "grad_steps", "batch_size", "buffer_size", "total_steps", "n_step")
        V.integers(_OWNER, self, sizes)
        V.integers(_OWNER, self, ("learning_starts",), minimum=0)
        if self.capacity // self.num_boats < self.n_step + 1:
            raise ValueError(
                f"{_OWNER}.buffer_size={self.buffer_size} is invalid: must hold at least "
                f"(n_step + 1) * num_boats = {(self.n_step + 1) * self.num_boats} transitions"
            )
        self._check_budget(_OWNER)
        for name in ("lr", "alpha_lr", "init_alpha", "reward_scale", "max_grad_norm"):
            V.positive(_OWNER, name, getattr(self, name))
        V.in_range(_OWNER, "gamma", self.gamma, 0.0, 1.0)
        V.in_range(_OWNER, "tau", self.tau, 0.0, 1.0)

    @property
    def capacity(self) -> int:
        return (self.buffer_size // self.num_boats) * self.num_boats

    @property
    def replay_ratio(self) -> float:
        """Transitions sampled for learning per transition collected."""
        return self.grad_steps * self.batch_size / (self.num_boats * self.rollout_len)

    @property
    def gradient_steps_per_update(self) -> int:
        return self.grad_steps


@struct.dataclass
class ReplayBuffer:
    """Transitions in the order they were written: ``[rows, boats, ...]``, one row per
    batched env step, so row r + 1 of a boat is its next step (until the buffer wraps)."""

    obs: jax.Array  # [R, B, D]
    action: jax.Array  # [R, B, A]
    reward: jax.Array  # [R, B] scaled
    next_obs: jax.Array  # [R, B, D] the observation after the step (final_obs at an episode end)
    terminated: jax.Array  # [R, B] the episode ended with no value after it
    done: jax.Array  # [R, B] the episode ended (terminated or truncated)
    row: jax.Array  # [] int32 next row to write
    rows_filled: jax.Array  # [] int32 rows written so far, at most R

    @classmethod
    def create(cls, rows: int, boats: int, obs_size: int, action_size: int):
        z = lambda *s: jnp.zeros((rows, boats, *s))  # noqa: E731
        return cls(z(obs_size), z(action_size), z(), z(obs_size), z(), z(), jnp.int32(0), jnp.int32(0))

    @property
    def size(self):
        """Transitions stored."""
        return self.rows_filled * self.obs.shape[1]

    def add(self, obs, action, reward, next_obs, terminated, done):
        """Write one batched env step (leading axis: boats) as the next row."""
        put = lambda buf, x: buf.at[self.row].set(x.astype(buf.dtype))  # noqa: E731
        rows = self.obs.shape[0]
        return self.replace(
            obs=put(self.obs, obs),
            action=put(self.action, action),
            reward=put(self.reward, reward),
            next_obs=put(self.next_obs, next_obs),
            terminated=put(self.terminated, terminated),
            done=put(self.done, done),
            row=(self.row + 1) % rows,
            rows_filled=jnp.minimum(self.rows_filled + 1, rows),
        )

    def sample(self, key, batch_size: int, n_step: int, gamma):
        """``batch_size`` n-step transitions: (obs, action, return, bootstrap obs,
        bootstrap discount), where the return is sum_j gamma^j r_j up to the episode's end
        and the discount is gamma^k (0 after a termination).  Starts are drawn among rows
        with ``n_step - 1`` rows written after them (needs ``rows_filled >= n_step``)."""
        rows, boats = self.obs.shape[:2]
        k_row, k_boat = jax.random.split(key)
        # age 0 is the newest row; a start needs n_step - 1 newer rows of the same boat.
        age = jax.random.randint(k_row, (batch_size,), n_step - 1, jnp.maximum(self.rows_filled, n_step))
        start = (self.row - 1 - age) % rows
        boat = jax.random.randint(k_boat, (batch_size,), 0, boats)
        alive = jnp.ones((batch_size,), bool)
        ret, discount = jnp.zeros((batch_size,)), jnp.ones((batch_size,))
        last = start  # the row whose next observation bootstraps the return
        for j in range(n_step):  # n_step is small and static: unrolled
            r = (start + j) % rows
            ret = ret + jnp.where(alive, discount * self.reward[r, boat], 0.0)
            last = jnp.where(alive, r, last)
            discount = jnp.where(alive, discount * gamma * (1.0 - self.terminated[r, boat]), discount)
            alive = alive & (self.done[r, boat] == 0)
        # One gather of the bootstrap observations (not one per step of the return).
        return self.obs[start, boat], self.action[start, boat], ret, self.next_obs[last, boat], discount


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
    grad_steps: jax.Array  # [] int32 gradient steps taken so far


_LOSSES = ("critic_loss", "actor_loss", "entropy", "q_mean")


def make_algorithm(cfg: SACConfig, env, env_params) -> Algorithm:
    A, D, B = env.action_size, env.observation_size, cfg.num_boats
    actor = SACActor(A, tuple(cfg.hidden))
    critic = TwinCritic(tuple(cfg.hidden), layer_norm=cfg.critic_layer_norm)
    target_entropy = -float(A) if cfg.target_entropy is None else cfg.target_entropy

    # One transformation for the actor and the critics (each keeps its own state); the
    # temperature has its own, faster one.
    tx = flat(optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.lr)))
    alpha_tx = optax.adam(cfg.alpha_lr)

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
            alpha_tx.init(log_alpha),
            ReplayBuffer.create(cfg.capacity // B, B, D, A),
            env_state,
            obs,
            k_next,
            jnp.int32(0),
            jnp.int32(0),
            jnp.int32(0),
        )

    def collect_step(state, _):
        key, k_act, k_rand, k_env = jax.random.split(state.key, 4)
        policy_action, _ = actor.apply(state.actor_params, state.obs).sample_and_log_prob(k_act)
        random_action = jax.random.uniform(k_rand, (B, A), minval=-1.0, maxval=1.0)
        warm = state.buffer.size < cfg.learning_starts
        action = jnp.where(warm, random_action, policy_action)
        obs, env_state, reward, terminated, _, info = env.step_batch(k_env, state.env_state, action, env_params)
        buffer = state.buffer.add(
            state.obs, action, reward * cfg.reward_scale, info["final_obs"], terminated, info["done"]
        )
        state = state.replace(buffer=buffer, env_state=env_state, obs=obs, key=key)
        return state, step_stats(info)

    def critic_loss(cp, state, batch, key):
        obs, action, ret, boot_obs, discount = batch
        alpha = jnp.exp(state.log_alpha)
        next_action, next_logp = actor.apply(state.actor_params, boot_obs).sample_and_log_prob(key)
        q_next = jnp.min(critic.apply(state.target_critic_params, boot_obs, next_action), axis=0)
        target = ret + discount * (q_next - alpha * next_logp)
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
        batch = state.buffer.sample(k_s, cfg.batch_size, cfg.n_step, cfg.gamma)
        (lc, q_mean), gc = jax.value_and_grad(critic_loss, has_aux=True)(state.critic_params, state, batch, k_c)
        upd, critic_opt = tx.update(gc, state.critic_opt, state.critic_params)
        critic_params = optax.apply_updates(state.critic_params, upd)
        state = state.replace(critic_params=critic_params, critic_opt=critic_opt)
        (la, entropy), ga = jax.value_and_grad(actor_loss, has_aux=True)(state.actor_params, state, batch[0], k_a)
        upd, actor_opt = tx.update(ga, state.actor_opt, state.actor_params)
        actor_params = optax.apply_updates(state.actor_params, upd)
        alpha_grad = jax.grad(lambda la_: -la_ * jax.lax.stop_gradient(target_entropy - entropy))(state.log_alpha)
        upd, alpha_opt = alpha_tx.update(alpha_grad, state.alpha_opt, state.log_alpha)
        log_alpha = optax.apply_updates(state.log_alpha, upd)
        target = optax.incremental_update(critic_params, state.target_critic_params, cfg.tau)
        state = state.replace(
            actor_params=actor_params,
            actor_opt=actor_opt,
            log_alpha=log_alpha,
            alpha_opt=alpha_opt,
            target_critic_params=target,
            key=key,
            grad_steps=state.grad_steps + 1,
        )
        losses = dict(zip(_LOSSES, (lc, la, entropy, q_mean), strict=True))
        return state, jax.tree.map(lambda a, x: a + x / cfg.grad_steps, acc, losses)

    def update(state: SACState):
        state, stats = jax.lax.scan(collect_step, state, None, cfg.rollout_len)
        zero = {k: jnp.float32(0.0) for k in _LOSSES}
        ready = (state.buffer.size >= jnp.maximum(cfg.learning_starts, cfg.batch_size)) & (
            state.buffer.rows_filled >= cfg.n_step
        )
        state, losses = jax.lax.cond(
            ready, lambda s: jax.lax.fori_loop(0, cfg.grad_steps, grad_step, (s, zero)), lambda s: (s, zero), state
        )
        env_steps = state.env_steps + B * cfg.rollout_len
        state = state.replace(update=state.update + 1, env_steps=env_steps)
        metrics = dict(
            losses,
            alpha=jnp.exp(state.log_alpha),
            env_steps=env_steps,
            grad_steps=state.grad_steps,
            replay_ratio=jnp.float32(cfg.replay_ratio),
        )
        metrics.update(episode_means(jax.tree.map(jnp.sum, stats)))
        return state, metrics

    def act(actor_params, carry, obs, reset):
        return carry, actor.apply(actor_params, obs).mode()

    return Algorithm(init, update, act, lambda n: None, cfg.num_updates, cfg.steps_per_update, lambda s: s.actor_params)
