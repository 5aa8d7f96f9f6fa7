"""Sensors: a 2-D lidar against circles and polygons."""

from usv_jax.sensors import lidar

__all__ = ["lidar"]
