"""On-policy rollout and truncation-correct GAE, shared by PPO and A2C.

Time-outs are not terminations.  When a boat's episode is truncated, the value of the
observation it ended in (``info["final_obs"]``, evaluated with the recurrent carry it had
reached) is folded into that step's reward, ``r + gamma V(s_final)``, and the return chain
is then cut as for any episode end.  That gives exactly the target r + gamma V(s_final)
of the time-out step without a second value buffer.  The critic does not run inside the
step loop for it: each boat's time-out observation (and carry) is held in a small
per-boat buffer (:class:`PendingTimeouts`), and one critic pass over that buffer after
the rollout gives every held value.  A boat times out at most once per
``env.time_limit()`` steps, so a rollout of T steps needs ceil(T / limit) slots per boat:
one for the usual T below the limit.

Episode statistics are reduced over boats inside the scan (sums and counts per step), so
nothing per boat per step leaves the device but the training batch itself.

Exploration noise can be correlated in time (``noise_correlation`` rho > 0): the standard
normal noise of each boat follows eps_t = rho eps_{t-1} + sqrt(1 - rho^2) z_t, drawn afresh
at each episode's first step, and the pre-squash action is mean + std * eps_t.  Every
step's noise is still N(0, 1), so each action has the policy's own marginal distribution
and its log-probability is the policy's, as the loss assumes; what changes is that a
deviation lasts about 1 / (1 - rho) steps, so a rollout explores whole manoeuvres (a turn
held for seconds) where white noise, smoothed by the rudder's rate limit and the hull,
averages out.  This is the AR(1) form of the correlated ("coloured") action noise of
Hollenstein, Martius & Piater (2024, "Colored noise in PPO", AAAI) and of Ornstein-
Uhlenbeck noise in DDPG; rho = 0 (default) is the usual white noise, drawn exactly as
before.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
from flax import struct

from usv_jax.agents.distributions import squash
from usv_jax.agents.networks import Policy


@struct.dataclass
class RolloutState:
    env_state: object
    obs: jax.Array  # [B, D] next observation to act on
    reset: jax.Array  # [B] bool: obs is the first of an episode
    carry: object  # recurrent carry [B, ...] (None for feed-forward networks)
    key: jax.Array
    teacher_carry: object = None  # the teacher's carry [B, ...] (None without a teacher)
    noise: jax.Array = None  # [B, A] last step's standard-normal exploration noise (None: white noise)


@struct.dataclass
class Batch:
    obs: jax.Array  # [T, B, D]
    raw_action: jax.Array  # [T, B, A] pre-tanh action
    log_prob: jax.Array  # [T, B]
    value: jax.Array  # [T, B, V]
    reward: jax.Array  # [T, B] scaled, truncation-bootstrapped extrinsic reward
    done: jax.Array  # [T, B] the episode ended at this step
    reset: jax.Array  # [T, B] obs[t] starts an episode
    bonus: jax.Array  # [T, B] raw intrinsic novelty of the next observation (0 without RND)
    teacher_action: jax.Array = None  # [T, B, A] the teacher's action on obs (None without one)


def init_rollout(
    env, env_params, policy: Policy, key, num_boats: int, teacher=None, noise_correlation: float = 0.0
) -> RolloutState:
    k_env, k_next = jax.random.split(key)
    obs, env_state = env.reset_batch(k_env, num_boats, env_params)
    teacher_carry = None if teacher is None else teacher.init_carry(num_boats)
    # Every boat starts an episode, so the first step draws fresh noise whatever is held here.
    noise = jnp.zeros((num_boats, env.action_size), jnp.float32) if noise_correlation else None
    return RolloutState(
        env_state, obs, jnp.ones((num_boats,), bool), policy.initial_carry(num_boats), k_next, teacher_carry, noise
    )


def correlated_noise(key, previous, reset, rho: float):
    """One step of the AR(1) standard-normal noise [B, A] (see the module docstring): fresh
    N(0, 1) where ``reset`` [B] marks an episode's first step, else rho x ``previous`` plus
    the innovation that keeps the variance at 1."""
    z = jax.random.normal(key, previous.shape, previous.dtype)
    return jnp.where(reset[:, None], z, rho * previous + (1.0 - rho * rho) ** 0.5 * z)


def collect(
    env,
    env_params,
    policy: Policy,
    params,
    rs: RolloutState,
    length: int,
    reward_scale,
    gamma,
    bonus_fn=None,
    bootstrap_timeouts: bool = True,
    teacher=None,
    noise_correlation: float = 0.0,
):
    """Run ``length`` steps of all boats.  Returns (rollout state, Batch, last values [B, V],
    carry at the start of the rollout, episode stats summed over the rollout).
    ``bootstrap_timeouts=False`` treats a time-out as a termination (no ``V(final_obs)``),
    the rule of rejax and PureJaxRL, for comparisons with them.  A ``teacher`` (an object
    with ``init_carry`` and ``act(None, carry, obs, reset, env_state) -> (carry, action)``, e.g.
    :class:`~usv_jax.agents.colreg_pilot.ColregPilot`) labels every observation the policy
    acts on with its own action (``Batch.teacher_action``); it does not act.
    ``noise_correlation`` (static, in [0, 1)) is rho of the module docstring; the rollout
    state must then come from ``init_rollout`` with the same value."""
    start_carry = rs.carry

    def step(state, _):
        rs, pending = state
        key, k_act, k_env = jax.random.split(rs.key, 3)
        carry, pi, values = policy.step(params, rs.carry, rs.obs, rs.reset)
        noise = rs.noise
        if noise_correlation:  # static: white noise is drawn as it always was
            noise = correlated_noise(k_act, rs.noise, rs.reset, noise_correlation)
            raw = pi.mean + jnp.exp(pi.log_std) * noise
            log_prob = pi.log_prob_raw(raw)
        else:
            raw, log_prob = pi.sample_raw(k_act)
        obs, env_state, reward, _, truncated, info = env.step_batch(k_env, rs.env_state, squash(raw), env_params)
        done = info["done"]
        bonus = bonus_fn(info["final_obs"]) if bonus_fn is not None else jnp.zeros_like(reward)
        tr = Batch(rs.obs, raw, log_prob, values, reward * reward_scale, done, rs.reset, bonus)
        teacher_carry = rs.teacher_carry
        if teacher is not None:
            teacher_carry, teacher_action = teacher.act(None, rs.teacher_carry, rs.obs, rs.reset, rs.env_state)
            tr = tr.replace(teacher_action=teacher_action)
        pending, slot = pending.hold(truncated, info["final_obs"], carry) if bootstrap_timeouts else (pending, None)
        stats = step_stats(info)
        return (RolloutState(env_state, obs, done, carry, key, teacher_carry, noise), pending), (tr, slot, stats)

    pending = None
    if bootstrap_timeouts:
        pending = PendingTimeouts.empty(timeout_slots(env, env_params, length), rs.obs, rs.carry)
    (rs, pending), (batch, slot, stats) = jax.lax.scan(step, (rs, pending), None, length)
    if bootstrap_timeouts:

        def value_of(carry, obs):
            return policy.step(params, carry, obs, jnp.zeros(obs.shape[:1], bool))[2][:, 0]

        batch = batch.replace(reward=batch.reward + gamma * pending.values(value_of, slot))
    _, _, last_values = policy.step(params, rs.carry, rs.obs, rs.reset)
    return rs, batch, last_values, start_carry, jax.tree.map(jnp.sum, stats)


def timeout_slots(env, env_params, length: int) -> int:
    """Time-outs one boat can have in ``length`` steps: ceil(length / limit) with the env's
    ``time_limit`` (``length`` when the env does not say)."""
    limit = getattr(env, "time_limit", lambda params: None)(env_params)
    return length if not limit else max(1, -(-length // int(limit)))


@struct.dataclass
class PendingTimeouts:
    """The observation (and carry) each boat timed out in during a rollout, held until one
    critic pass after it (:meth:`values`).  ``S`` slots per boat, filled in order."""

    obs: jax.Array  # [S, B, D]
    carry: object  # [S, B, ...] recurrent carry after the time-out step (None for an MLP)
    count: jax.Array  # [B] int32 slots filled

    @classmethod
    def empty(cls, slots: int, obs, carry) -> PendingTimeouts:
        stack = lambda x: jnp.zeros((slots, *x.shape), x.dtype)  # noqa: E731
        return cls(stack(obs), jax.tree.map(stack, carry), jnp.zeros(obs.shape[:1], jnp.int32))

    def hold(self, truncated, final_obs, carry) -> tuple[PendingTimeouts, jax.Array]:
        """Store the truncated boats' ``final_obs`` and carry in their next slot.  Returns
        the buffer and each boat's slot [B] (-1 where not truncated)."""
        slot = jnp.where(truncated, self.count, -1)
        here = slot[None, :] == jnp.arange(self.obs.shape[0])[:, None]  # [S, B]

        def put(buffer, x):
            mask = here.reshape(here.shape + (1,) * (x.ndim - 1))
            return jnp.where(mask, x[None], buffer)

        held = PendingTimeouts(
            put(self.obs, final_obs), jax.tree.map(put, self.carry, carry), self.count + truncated.astype(jnp.int32)
        )
        return held, slot

    def values(self, value_of, slot):
        """``value_of(carry, obs)`` of the held time-outs at the steps they happened:
        [T, B] from the slots [T, B] that :meth:`hold` returned, 0 where no time-out."""
        S, B = self.obs.shape[:2]
        flat = lambda x: x.reshape(S * B, *x.shape[2:])  # noqa: E731
        v = value_of(jax.tree.map(flat, self.carry), flat(self.obs)).reshape(S, B)
        held = jnp.take_along_axis(v, jnp.maximum(slot, 0), axis=0)  # [T, B]
        return jnp.where(slot >= 0, held, 0.0)


def step_stats(info) -> dict:
    """Sums over boats of the episodes that ended in this step (see :func:`episode_means`)."""
    d = info["done"].astype(jnp.float32)
    stats = {
        "episodes": jnp.sum(d),
        "success": jnp.sum(d * info["success"]),
        "collision": jnp.sum(d * info["collision"]),
        "episode_return": jnp.sum(d * info["episode_return"]),
        "episode_length": jnp.sum(d * info["episode_length"]),
        "path_length": jnp.sum(d * info["path_length"] * info["success"]),
    }
    if "violation" in info:  # USVEnv(end_on_violation=True): episodes ended by a broken rule
        stats["violation"] = jnp.sum(d * info["violation"])
    return stats


def gae(values, last_value, rewards, dones, gamma, lam):
    """Generalised advantage estimation over time-major [T, B] arrays.
    Returns (advantages, value targets)."""
    # Trace-time checks: a value head of the wrong width or a batch-major array would
    # otherwise broadcast silently into wrong advantages.
    chex.assert_equal_shape([values, rewards, dones])
    chex.assert_rank([values, last_value], [2, 1])
    chex.assert_equal_shape([values[0], last_value])

    def body(carry, x):
        adv_next, v_next = carry
        r, d, v = x
        keep = 1.0 - d
        delta = r + gamma * v_next * keep - v
        adv = delta + gamma * lam * keep * adv_next
        return (adv, v), adv

    _, adv = jax.lax.scan(
        body, (jnp.zeros_like(last_value), last_value), (rewards, dones.astype(jnp.float32), values), reverse=True
    )
    return adv, adv + values


def episode_means(stats: dict) -> dict:
    """Per-episode means from summed stats (NaN when no episode ended)."""
    n = stats["episodes"]
    safe = jnp.maximum(n, 1.0)
    out = {"episodes": n}
    for k in ("success", "collision", "episode_return", "episode_length", "violation"):
        if k in stats:
            out[k] = jnp.where(n > 0, stats[k] / safe, jnp.nan)
    out["path_length"] = jnp.where(
        stats["success"] > 0, stats["path_length"] / jnp.maximum(stats["success"], 1.0), jnp.nan
    )
    return out
