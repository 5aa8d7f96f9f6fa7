"""The USV environment: state, params, observation, reward, wrappers; and a diagnostic
memory task on the same API (:class:`CueMemoryEnv`)."""

from usv_jax.env.cue_memory import CueMemoryEnv
from usv_jax.env.reward import RewardParams
from usv_jax.env.usv_env import Box, EnvParams, EnvState, USVEnv

__all__ = ["Box", "CueMemoryEnv", "EnvParams", "EnvState", "RewardParams", "USVEnv"]
