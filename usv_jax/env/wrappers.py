"""Adapters between :class:`USVEnv`'s batch API and the field's other env APIs.

``from_gymnax(env, env_params)`` gives a gymnax environment (gymnax 1.x, continuous
``Box`` actions) the batch API that every ``make_algorithm`` takes, so the four learners
can be checked on the field's standard tasks (``Pendulum-v1``, ...); see
:class:`GymnaxBatchEnv`.

``GymnasiumVectorEnv`` (needs the optional ``gymnasium`` extra) exposes a batch of boats as
a ``gymnasium.vector.VectorEnv`` that steps all of them in one jitted call.  It uses
gymnasium's ``SAME_STEP`` autoreset mode: when a boat's episode ends, the returned
observation is already the first of its next episode and ``infos["final_obs"]`` holds the
last observation of the one that ended (``infos["_final_obs"]`` marks which boats).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from usv_jax.env.batch import BatchAPI
from usv_jax.env.usv_env import EnvParams, USVEnv

try:  # gymnasium is optional: everything else in usv_jax works without it.
    import gymnasium
    from gymnasium.vector import AutoresetMode, VectorEnv
except ImportError:  # pragma: no cover - exercised only without the extra
    gymnasium = None
    VectorEnv = object


class GymnasiumVectorEnv(VectorEnv):
    """``num_envs`` boats of ``env`` under ``params`` as a gymnasium vector env."""

    def __init__(self, env: USVEnv, params: EnvParams | None = None, num_envs: int = 8, seed: int = 0):
        if gymnasium is None:
            raise ImportError("GymnasiumVectorEnv needs gymnasium: pip install 'usv-jax[gymnasium]'")
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} is invalid: must be an integer >= 1")
        self.env = env
        self.params = env.default_params if params is None else params
        self.num_envs = num_envs
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}
        n = env.observation_size
        self.single_observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.single_action_space = gymnasium.spaces.Box(-1.0, 1.0, (env.action_size,), np.float32)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self._reset = jax.jit(env.reset_batch, static_argnums=1)
        self._step = jax.jit(env.step_batch)
        self._key = jax.random.key(seed)
        self._state = None

    def reset(self, *, seed: int | None = None, options=None):
        if seed is not None:
            self._key = jax.random.key(seed)
        self._key, k = jax.random.split(self._key)
        obs, self._state = self._reset(k, self.num_envs, self.params)
        return np.asarray(obs), {}

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        actions = jnp.asarray(np.asarray(actions, np.float32).reshape(self.num_envs, -1))
        self._key, k = jax.random.split(self._key)
        obs, self._state, reward, terminated, truncated, info = self._step(k, self._state, actions, self.params)
        done = np.asarray(info["done"])
        infos = {
            "final_obs": np.asarray(info["final_obs"]),
            "_final_obs": done,
            "success": np.asarray(info["success"]),
            "collision": np.asarray(info["collision"]),
            "episode_return": np.asarray(info["episode_return"]),
            "episode_length": np.asarray(info["episode_length"]),
        }
        return (np.asarray(obs), np.asarray(reward, np.float64), np.asarray(terminated), np.asarray(truncated), infos)


@struct.dataclass
class GymnaxEpisodeState:
    env_state: object  # the gymnax env's own state
    episode_return: jax.Array  # [] undiscounted return so far
    episode_length: jax.Array  # [] int32 steps so far


class GymnaxBatchEnv(BatchAPI):
    """A gymnax environment behind the batch API of :class:`USVEnv` (made by
    :func:`from_gymnax`).

    - Actions: the learners act in [-1, 1]^A; they are mapped affinely onto the env's
      ``Box`` bounds (Pendulum-v1: torque in [-2, 2] N m).  Discrete spaces are refused.
    - Observations are flattened to float32 vectors of ``observation_size``.
    - Episodes auto-reset here (from ``reset_env``/``step_env``), so ``info["final_obs"]``
      holds the last observation of an episode that ended, as the learners need for
      time-out bootstrapping.
    - Time-outs are truncations: an episode that reaches
      ``env_params.max_steps_in_episode`` steps is ``truncated``, not ``terminated``.
      gymnax 1.0's ``step_env`` folds the time limit into its ``done``; where the env
      has ``is_truncated`` (gymnax >= 1.1) its ``done`` excludes it already.  A natural
      end on the very last step therefore reads as a truncation under gymnax 1.0.
    - ``info`` carries what the learners' episode statistics read: ``done``,
      ``episode_return``, ``episode_length``, and ``success``/``collision``/
      ``path_length`` as zeros (the standard tasks have no such notion).
    """

    def __init__(self, env, env_params=None):
        self.env = env
        self.default_params = env.default_params if env_params is None else env_params
        space = env.action_space(self.default_params)
        low, high = getattr(space, "low", None), getattr(space, "high", None)
        if low is None or high is None or getattr(space, "shape", None) in (None, ()):
            raise ValueError(
                f"from_gymnax: env {getattr(env, 'name', type(env).__name__)!r} has action space "
                f"{space!r}; only continuous Box spaces are supported"
            )
        self.action_size = int(np.prod(space.shape))
        self._low = jnp.broadcast_to(jnp.asarray(low, jnp.float32), space.shape).reshape(-1)
        self._high = jnp.broadcast_to(jnp.asarray(high, jnp.float32), space.shape).reshape(-1)
        self._action_shape = tuple(space.shape)
        self.observation_size = int(np.prod(env.observation_space(self.default_params).shape))
        self.max_steps = int(getattr(self.default_params, "max_steps_in_episode", 0)) or None
        self._time_limit_in_done = not hasattr(env, "is_truncated")

    def _obs(self, obs):
        return jnp.asarray(obs, jnp.float32).reshape(-1)

    def time_limit(self, params=None) -> int:
        """Episodes time out at ``max_steps_in_episode`` steps (never without one)."""
        return self.max_steps if self.max_steps is not None else int(jnp.iinfo(jnp.int32).max)

    def reset(self, key, params=None):
        params = self.default_params if params is None else params
        obs, env_state = self.env.reset_env(key, params)
        # Strong dtypes: a weak-typed leaf (Pendulum's ``last_u``) turns strong after one
        # step, and a state whose types change recompiles every jitted chunk it enters.
        env_state = jax.tree.map(lambda x: jnp.asarray(x, dtype=jnp.asarray(x).dtype), env_state)
        return self._obs(obs), GymnaxEpisodeState(env_state, jnp.float32(0.0), jnp.int32(0))

    def step(self, key, state: GymnaxEpisodeState, action, params=None):
        """Returns (obs, state, reward, terminated, truncated, info), auto-resetting."""
        params = self.default_params if params is None else params
        k_step, k_reset = jax.random.split(key)
        scaled = self._low + (jnp.clip(action, -1.0, 1.0) + 1.0) * 0.5 * (self._high - self._low)
        obs, env_state, reward, done, _ = self.env.step_env(
            k_step, state.env_state, scaled.reshape(self._action_shape), params
        )
        reward = jnp.asarray(reward, jnp.float32).reshape(())
        length = state.episode_length + 1
        episode_return = state.episode_return + reward
        timed_out = length >= self.time_limit()
        done = jnp.asarray(done, bool).reshape(())
        terminated = done & ~timed_out if self._time_limit_in_done else done
        truncated = timed_out & ~terminated
        ended = terminated | truncated
        final_obs = self._obs(obs)
        reset_obs, reset_state = self.reset(k_reset, params)
        next_state = jax.tree.map(
            lambda r, s: jnp.where(ended, r, s), reset_state, GymnaxEpisodeState(env_state, episode_return, length)
        )
        zero = jnp.float32(0.0)
        info = {
            "done": ended,
            "final_obs": final_obs,
            "episode_return": episode_return,
            "episode_length": length,
            "success": jnp.zeros((), bool),
            "collision": jnp.zeros((), bool),
            "path_length": zero,
        }
        return jnp.where(ended, reset_obs, final_obs), next_state, reward, terminated, truncated, info


def from_gymnax(env, env_params=None) -> GymnaxBatchEnv:
    """``env`` (a gymnax environment, e.g. ``gymnax.make("Pendulum-v1")[0]``) under
    ``env_params`` (default: its own) with the batch API the learners take::

        env, env_params = gymnax.make("Pendulum-v1")
        batch_env = from_gymnax(env, env_params)
        algo = ppo.make_algorithm(cfg, batch_env, batch_env.default_params)
    """
    return GymnaxBatchEnv(env, env_params)
