"""usv-jax: JAX-native, end-to-end vectorised RL for USV obstacle avoidance."""

from usv_jax.env import EnvParams, EnvState, USVEnv

__version__ = "0.1.0"
__all__ = ["EnvParams", "EnvState", "USVEnv", "__version__"]
