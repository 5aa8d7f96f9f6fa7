"""Benchmark scripts (never timed tests).  ``usv-jax bench env`` calls :func:`bench_env`."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp


def bench_env(scenario: str, batch_sizes, steps: int = 50, repeats: int = 3, pool_size: int = 64):
    """Throughput of the full env step (actuators, dynamics, obstacle motion, contact, lidar,
    observation, reward, auto-reset) under ``jit(vmap)``, ``steps`` steps per call in a
    ``lax.scan`` with uniform random actions.  Compile time is measured apart; the best of
    ``repeats`` timed calls is reported."""
    from usv_jax import USVEnv

    env = USVEnv(scenario, pool_size=pool_size)
    params = env.default_params
    rows = []
    for B in batch_sizes:
        def run(key, n=B):
            k0, k1 = jax.random.split(key)
            obs, state = env.reset_batch(k0, n, params)

            def body(carry, k):
                state, acc = carry
                ka, ks = jax.random.split(k)
                action = jax.random.uniform(ka, (n, 2), minval=-1.0, maxval=1.0)
                obs, state, reward, term, trunc, info = env.step_batch(ks, state, action, params)
                bad = jnp.any(~jnp.isfinite(obs)) | jnp.any(~jnp.isfinite(reward))
                return (state, acc + jnp.sum(info["done"]) + 1_000_000 * bad), None

            (state, acc), _ = jax.lax.scan(body, (state, jnp.int32(0)), jax.random.split(k1, steps))
            return acc

        t0 = time.perf_counter()
        compiled = jax.jit(run).lower(jax.random.key(0)).compile()
        compile_s = time.perf_counter() - t0
        jax.block_until_ready(compiled(jax.random.key(1)))
        best = float("inf")
        for r in range(repeats):
            t = time.perf_counter()
            acc = jax.block_until_ready(compiled(jax.random.key(2 + r)))
            best = min(best, time.perf_counter() - t)
        if int(acc) >= 1_000_000:
            raise RuntimeError(f"non-finite observation or reward at {B} boats")
        rows.append({"boats": B, "boat_steps_per_s": B * steps / best, "ms_per_step": 1e3 * best / steps,
                     "compile_s": compile_s, "episodes_ended": int(acc)})
    return rows
