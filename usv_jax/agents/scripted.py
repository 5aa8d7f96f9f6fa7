"""A scripted reactive controller on the ego observation: a baseline and a demo driver.

Steer towards the goal bearing, pushed away from close lidar returns (each ray repels
with its closeness squared, weighted towards the bow), and slow down when something is
close ahead.  Pure and jittable: ``action = reactive_action(obs, n_rays, fov_deg)``.
"""

from __future__ import annotations

import jax.numpy as jnp


def reactive_action(obs, n_rays: int = 180, fov_deg: float = 180.0, repulsion: float = 3.0):
    """Action in [-1, 1]^2 from one ego observation (see :mod:`usv_jax.env.observation`)."""
    goal_bearing = jnp.arctan2(obs[2], obs[1])  # body frame, + to starboard
    closeness = obs[8 : 8 + n_rays]
    half = jnp.deg2rad(fov_deg) / 2
    angles = jnp.linspace(-half, half, n_rays) if n_rays > 1 else jnp.zeros(1)
    weight = jnp.cos(angles) ** 2
    push = -jnp.sum(weight * closeness**2 * jnp.sign(angles + 1e-6)) / jnp.sum(weight) * n_rays / 20
    steer = goal_bearing + repulsion * push
    rudder = jnp.clip(2.0 * steer, -1.0, 1.0)
    ahead = jnp.max(jnp.where(jnp.abs(angles) < 0.35, closeness, 0.0))
    throttle = jnp.clip(1.0 - 1.2 * jnp.maximum(ahead - 0.4, 0.0), 0.2, 1.0)
    return jnp.stack([throttle, rudder])
