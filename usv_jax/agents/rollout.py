"""On-policy rollout and truncation-correct GAE, shared by PPO and A2C.

Time-outs are not terminations.  When a boat's episode is truncated, the value of the
observation it ended in (``info["final_obs"]``, evaluated with the recurrent carry it had
reached) is folded into that step's reward, ``r + gamma V(s_final)``, and the return chain
is then cut as for any episode end.  That gives exactly the target r + gamma V(s_final)
of the time-out step without a second value buffer.  The extra critic pass runs only in
steps where some boat is truncated, and only on those boats when they are few
(:func:`truncation_values`).

Episode statistics are reduced over boats inside the scan (sums and counts per step), so
nothing per boat per step leaves the device but the training batch itself.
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


def init_rollout(env, env_params, policy: Policy, key, num_boats: int, teacher=None) -> RolloutState:
    k_env, k_next = jax.random.split(key)
    obs, env_state = env.reset_batch(k_env, num_boats, env_params)
    teacher_carry = None if teacher is None else teacher.init_carry(num_boats)
    return RolloutState(
        env_state, obs, jnp.ones((num_boats,), bool), policy.initial_carry(num_boats), k_next, teacher_carry
    )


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
):
    """Run ``length`` steps of all boats.  Returns (rollout state, Batch, last values [B, V],
    carry at the start of the rollout, episode stats summed over the rollout).
    ``bootstrap_timeouts=False`` treats a time-out as a termination (no ``V(final_obs)``),
    the rule of rejax and PureJaxRL, for comparisons with them.  A ``teacher`` (an object
    with ``init_carry`` and ``act(None, carry, obs, reset) -> (carry, action)``, e.g.
    :class:`~usv_jax.agents.colreg_pilot.ColregPilot`) labels every observation the policy
    acts on with its own action (``Batch.teacher_action``); it does not act."""
    start_carry = rs.carry

    def step(rs, _):
        key, k_act, k_env = jax.random.split(rs.key, 3)
        carry, pi, values = policy.step(params, rs.carry, rs.obs, rs.reset)
        raw, log_prob = pi.sample_raw(k_act)
        obs, env_state, reward, _, truncated, info = env.step_batch(k_env, rs.env_state, squash(raw), env_params)

        def value_of(carry, obs):
            return policy.step(params, carry, obs, jnp.zeros(obs.shape[:1], bool))[2][:, 0]

        if bootstrap_timeouts:
            v_final = truncation_values(value_of, truncated, info["final_obs"], carry)
        else:
            v_final = jnp.zeros_like(reward)
        done = info["done"]
        bonus = bonus_fn(info["final_obs"]) if bonus_fn is not None else jnp.zeros_like(reward)
        tr = Batch(
            rs.obs,
            raw,
            log_prob,
            values,
            reward * reward_scale + gamma * v_final,  # v_final is 0 where not truncated
            done,
            rs.reset,
            bonus,
        )
        teacher_carry = rs.teacher_carry
        if teacher is not None:
            teacher_carry, teacher_action = teacher.act(None, rs.teacher_carry, rs.obs, rs.reset)
            tr = tr.replace(teacher_action=teacher_action)
        stats = step_stats(info)
        return RolloutState(env_state, obs, done, carry, key, teacher_carry), (tr, stats)

    rs, (batch, stats) = jax.lax.scan(step, rs, None, length)
    _, _, last_values = policy.step(params, rs.carry, rs.obs, rs.reset)
    return rs, batch, last_values, start_carry, jax.tree.map(jnp.sum, stats)


def truncation_values(value_of, truncated, final_obs, carry, slots: int | None = None):
    """``value_of(carry, final_obs)`` [B] where ``truncated`` [B], 0 elsewhere, computing
    as little of it as the step needs: nothing when no boat is truncated (most steps);
    when at most ``slots`` are (default B // 16), the value of only those boats, gathered
    into ``slots`` rows and scattered back; otherwise (boats that started together and
    time out together) all ``B`` rows.  Every branch gives the truncated boats the same
    values (per-row network passes), so the choice changes speed, not learning."""
    B = truncated.shape[0]
    slots = max(1, B // 16) if slots is None else slots
    count = jnp.sum(truncated)

    def few():
        idx = jnp.nonzero(truncated, size=slots, fill_value=0)[0]
        v = value_of(jax.tree.map(lambda c: c[idx], carry), final_obs[idx])
        # Unused slots repeat boat 0 and add 0 to it.
        return jnp.zeros((B,), v.dtype).at[idx].add(jnp.where(jnp.arange(slots) < count, v, 0.0))

    def every():
        return jnp.where(truncated, value_of(carry, final_obs), 0.0)

    branch = jnp.where(count == 0, 0, jnp.where(count <= slots, 1, 2))
    return jax.lax.switch(branch, [lambda: jnp.zeros((B,), jnp.float32), few, every])


def step_stats(info) -> dict:
    """Sums over boats of the episodes that ended in this step (see :func:`episode_means`)."""
    d = info["done"].astype(jnp.float32)
    return {
        "episodes": jnp.sum(d),
        "success": jnp.sum(d * info["success"]),
        "collision": jnp.sum(d * info["collision"]),
        "episode_return": jnp.sum(d * info["episode_return"]),
        "episode_length": jnp.sum(d * info["episode_length"]),
        "path_length": jnp.sum(d * info["path_length"] * info["success"]),
    }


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
    for k in ("success", "collision", "episode_return", "episode_length"):
        out[k] = jnp.where(n > 0, stats[k] / safe, jnp.nan)
    out["path_length"] = jnp.where(
        stats["success"] > 0, stats["path_length"] / jnp.maximum(stats["success"], 1.0), jnp.nan
    )
    return out
