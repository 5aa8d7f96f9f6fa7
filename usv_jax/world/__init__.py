"""Obstacles, their motion and contact, and scenario generation."""

from usv_jax.world.obstacles import (
    Obstacles,
    hull_clearance,
    make_obstacles,
    move_obstacles,
    points_in_polygons,
    stack_obstacles,
)

__all__ = ["Obstacles", "hull_clearance", "make_obstacles", "move_obstacles", "points_in_polygons", "stack_obstacles"]
