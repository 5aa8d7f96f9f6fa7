"""The USV environment: state, params, observation, reward, wrappers."""

from usv_jax.env.reward import RewardParams
from usv_jax.env.usv_env import Box, EnvParams, EnvState, USVEnv

__all__ = ["Box", "EnvParams", "EnvState", "RewardParams", "USVEnv"]
