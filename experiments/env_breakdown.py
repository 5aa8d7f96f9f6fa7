#!/usr/bin/env python
"""Where the env step's time goes at one batch size, and whether chunking the batch helps.

Times, in one process and best of 3 after a warm-up call (compile apart), ``--steps``
env steps in a ``lax.scan`` of:

- the full step with its observation used (what training pays);
- the full step with the observation unused, so XLA drops the lidar (everything else);
- the lidar alone, ``vmap``-ped over the boats' poses;
- the vessel dynamics alone (actuators and 2 RK4 sub-steps of MMG) and the obstacle
  motion alone;
- the full step with the boats stepped in chunks (``lax.map(..., batch_size=k)``).

    python experiments/env_breakdown.py --boats 4096 --chunks 64,256,1024
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

from usv_jax import USVEnv
from usv_jax.bench import best_time
from usv_jax.dynamics import vessel_step
from usv_jax.sensors import lidar
from usv_jax.world.obstacles import move_obstacles


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_complex")
    ap.add_argument("--boats", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--chunks", default="64,256,1024")
    args = ap.parse_args()
    env = USVEnv(args.scenario, pool_size=64)
    params = env.default_params
    B, S = args.boats, args.steps
    _, state = env.reset_batch(jax.random.key(0), B, params)

    def pose(s):
        return jnp.stack([s.vessel.x, s.vessel.y, s.vessel.psi], -1)

    def step_batch(key, s, actions, chunk=None):
        if chunk is None:
            return env.step_batch(key, s, actions, params)
        step = lambda x: env.step(x[0], x[1], x[2], params)  # noqa: E731
        return jax.lax.map(step, (jax.random.split(key, B), s, actions), batch_size=chunk)

    def full(chunk=None, use_obs=True):
        def body(s, k):
            ka, ks = jax.random.split(k)
            actions = jax.random.uniform(ka, (B, 2), minval=-1.0, maxval=1.0)
            obs, s2 = step_batch(ks, s, actions, chunk)[:2]
            # Feeding the observation into the carried state keeps XLA from dropping it.
            return (s2.replace(path_length=s2.path_length + jnp.sum(obs, -1)) if use_obs else s2), None

        return body

    def lidar_only(s, k):
        jitter = 1e-3 * jax.random.normal(k, (B, 3))  # a new pose each step, as in the env
        reading = jax.vmap(lidar.scan, in_axes=(0, 0, None))(pose(s) + jitter, s.obstacles, env.lidar)
        return s.replace(path_length=s.path_length + jnp.sum(reading.distance, -1)), None

    dist = params.disturbance

    def dynamics_only(s, k):
        actions = jax.random.uniform(k, (B, 2), minval=-1.0, maxval=1.0)
        vs = jax.vmap(vessel_step, in_axes=(0, 0, None, None, None, None))(
            s.vessel, actions, params.vessel, dist, params.dt, params.substeps
        )
        return s.replace(vessel=vs), None

    def obstacles_only(s, k):
        current = jnp.stack([dist.current_x, dist.current_y])
        moved = jax.vmap(move_obstacles, in_axes=(0, 0, 0, 0) + (None,) * 5)(
            s.obstacles,
            s.drift_offset,
            s.drift_velocity,
            jax.random.split(k, B),
            params.dt,
            current,
            params.drift_sigma,
            params.drift_max_speed,
            params.drift_radius,
        )
        return s.replace(obstacles=moved[0], drift_offset=moved[1], drift_velocity=moved[2]), None

    cases = [
        ("full step", full()),
        ("full step, observation unused (no lidar)", full(use_obs=False)),
        ("lidar alone", lidar_only),
        ("vessel dynamics alone", dynamics_only),
        ("obstacle motion alone", obstacles_only),
    ]
    cases += [(f"full step in chunks of {k}", full(int(k))) for k in args.chunks.split(",") if k]
    keys = jax.random.split(jax.random.key(1), S)
    print(f"{args.scenario}, {B} boats, {env.lidar.n_rays} rays, jax {jax.__version__}")
    for name, body in cases:
        run = jax.jit(lambda s, body=body: jax.lax.scan(body, s, keys)[0])
        best = best_time(run, state, repeats=3)
        print(f"{name:44s} {1e3 * best / S:7.2f} ms per step  {B * S / best:9,.0f} boat-steps/s")


if __name__ == "__main__":
    main()
