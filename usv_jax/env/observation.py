"""Observation encodings.

``ego`` (default): body-frame and normalised, size 8 + n_rays (+ n_rays with ray velocity):
  [goal distance / 200 m (clipped at 2), cos and sin of the goal bearing in the body frame,
   u / U0, v / U0, r L / U0, n / n_max, delta / delta_max,
   lidar closeness 1 - d / max_range per ray (0 = nothing within range, 1 = touching),
   optionally the closing speed of what each ray hits / U0 (positive: approaching)].
``paper``: the paper's layout, size 10 + n_rays: [goal x, goal y, boat x, boat y] / 100 m,
  velocity over ground (vx, vy) / U0, the point hit by the shortest ray (x, y) / 100 m and
  that obstacle's velocity / U0 (zeros when nothing is within range), then each ray's
  distance / max_range with -1 where nothing is hit.
"""

from __future__ import annotations

import jax.numpy as jnp

from usv_jax.dynamics.disturbances import world_to_body

GOAL_SCALE = 200.0
POSITION_SCALE = 100.0
MODES = ("ego", "paper")


def observation_size(mode: str, n_rays: int, ray_velocity: bool) -> int:
    if mode == "ego":
        return 8 + n_rays * (2 if ray_velocity else 1)
    return 10 + n_rays


def encode(mode: str, ray_velocity: bool, vessel_state, ground_velocity, goal, reading, vessel, lidar_params):
    """Observation vector (float32) for one boat."""
    s = vessel_state
    U0 = vessel.design_speed
    if mode == "ego":
        dx, dy = goal[0] - s.x, goal[1] - s.y
        bx, by = world_to_body(s.psi, dx, dy)
        dist = jnp.sqrt(dx * dx + dy * dy + 1e-12)
        parts = [
            jnp.stack(
                [
                    jnp.minimum(dist / GOAL_SCALE, 2.0),
                    bx / dist,
                    by / dist,
                    s.u / U0,
                    s.v / U0,
                    s.r * vessel.L / U0,
                    s.n / vessel.n_max,
                    s.delta / vessel.delta_max,
                ]
            ),
            1.0 - reading.distance / lidar_params.max_range,
        ]
        if ray_velocity:
            world = s.psi + reading.angles
            rel_x = reading.obstacle_velocity[:, 0] - ground_velocity[0]
            rel_y = reading.obstacle_velocity[:, 1] - ground_velocity[1]
            closing = -(rel_x * jnp.cos(world) + rel_y * jnp.sin(world))
            parts.append(jnp.where(reading.hit, closing / U0, 0.0))
        return jnp.concatenate(parts).astype(jnp.float32)
    nearest = jnp.argmin(reading.distance)
    any_hit = jnp.any(reading.hit)
    ang = s.psi + reading.angles[nearest]
    hx = s.x + reading.distance[nearest] * jnp.cos(ang)
    hy = s.y + reading.distance[nearest] * jnp.sin(ang)
    hv = reading.obstacle_velocity[nearest]
    head = jnp.stack([goal[0], goal[1], s.x, s.y]) / POSITION_SCALE
    vel = jnp.stack([ground_velocity[0], ground_velocity[1]]) / U0
    obst = jnp.where(any_hit, jnp.stack([hx / POSITION_SCALE, hy / POSITION_SCALE, hv[0] / U0, hv[1] / U0]), 0.0)
    rays = jnp.where(reading.hit, reading.distance / lidar_params.max_range, -1.0)
    return jnp.concatenate([head, vel, obst, rays]).astype(jnp.float32)
