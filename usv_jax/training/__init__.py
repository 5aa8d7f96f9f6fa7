"""Composing agents with envs: configs and presets, the chunked host loop, checkpoints."""

from usv_jax.training.config import EnvConfig, TrainConfig, preset
from usv_jax.training.loop import train

__all__ = ["EnvConfig", "TrainConfig", "preset", "train"]
