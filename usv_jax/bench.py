"""Benchmark scripts (never timed tests).  ``usv-jax bench env`` calls :func:`bench_env`."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp


def best_time(fn, *args, repeats: int = 5) -> float:
    """Best wall seconds of ``repeats`` calls of ``fn(*args)`` after one warm-up call
    (compilation, first allocations), each waited for with ``block_until_ready``."""
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best


def bench_env(scenario: str, batch_sizes, steps: int = 50, repeats: int = 3, pool_size: int = 64):
    """Throughput of the full env step (actuators, dynamics, obstacle motion, contact, lidar,
    observation, reward, auto-reset) under ``jit(vmap)``, ``steps`` steps per call in a
    ``lax.scan`` with uniform random actions.  Compile time is measured apart; the best of
    ``repeats`` timed calls is reported."""
    from usv_jax.env import USVEnv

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
        rows.append(
            {
                "boats": B,
                "boat_steps_per_s": B * steps / best,
                "ms_per_step": 1e3 * best / steps,
                "compile_s": compile_s,
                "episodes_ended": int(acc),
            }
        )
    return rows


def bench_train(algos, batch_sizes, scenario: str = "paper_simple", updates: int = 3, repeats: int = 1, overrides=()):
    """Training throughput: env steps per second of ``updates`` full updates (rollout +
    learning) of each algorithm's preset (plus ``overrides``, ``agent.field=value``) at each
    number of boats, one seed, compile time apart; the best of ``repeats`` timed calls."""
    import dataclasses

    from usv_jax.agents.common import run_updates
    from usv_jax.training import config as C

    rows = []
    for algo_name in algos:
        for B in batch_sizes:
            base = C.apply_overrides(C.preset(algo_name), overrides)
            agent = base.agent
            changes = {"num_boats": B}
            if algo_name == "sac":
                changes["buffer_size"] = max(agent.buffer_size, 4 * B * agent.rollout_len)
                changes["learning_starts"] = 0
            agent = dataclasses.replace(agent, **changes)
            agent = dataclasses.replace(agent, total_steps=agent.steps_per_update * updates * (repeats + 2))
            cfg = dataclasses.replace(base, env=dataclasses.replace(base.env, scenario=scenario), agent=agent)
            env, env_params = cfg.env.make()
            algo = C.make_algorithm(cfg, env, env_params)
            state = jax.jit(algo.init)(jax.random.key(0))
            t0 = time.perf_counter()
            fn = jax.jit(lambda s, algo=algo: run_updates(algo, s, updates)).lower(state).compile()
            compile_s = time.perf_counter() - t0
            state, _ = jax.block_until_ready(fn(state))
            best = float("inf")
            for _ in range(repeats):
                t = time.perf_counter()
                state, _ = jax.block_until_ready(fn(state))
                best = min(best, time.perf_counter() - t)
            rows.append(
                {
                    "algo": algo_name,
                    "overrides": list(overrides),
                    "boats": B,
                    "steps_per_update": algo.steps_per_update,
                    "env_steps_per_s": updates * algo.steps_per_update / best,
                    "s_per_update": best / updates,
                    "compile_s": compile_s,
                }
            )
    return rows
