"""Adapters around :class:`USVEnv`.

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
