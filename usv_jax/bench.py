"""Benchmark scripts (never timed tests).  ``usv-jax bench env`` calls :func:`bench_env`.

This module imports nothing of ``usv_jax`` at its top, so ``experiments/bench_commits.py``
can load it by path beside an older version of the package."""

from __future__ import annotations

import dataclasses
import math
import statistics
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp


def best_time(fn, *args, repeats: int = 5) -> float:
    """Best wall seconds of ``repeats`` calls of ``fn(*args)`` after one warm-up call
    (compilation, first allocations), each waited for with ``block_until_ready``.
    For kernels of milliseconds (the roofline's ceilings); training figures use
    :func:`timed_windows`."""
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best


@dataclasses.dataclass
class Side:
    """One thing to time: ``step(state) -> state`` does ``units`` of work (env steps, say)
    per call; ``state`` is threaded through the calls (a train state), so each call does
    new work.  ``step`` may be a jitted function or any Python callable (a peer library's
    ``learn``); the result is waited for with ``block_until_ready``."""

    step: Callable
    state: object
    units: float
    compile_s: float = 0.0  # how long building ``step`` took (not timed by timed_windows)


def timed_windows(sides: dict, seconds: float = 5.0, repeats: int = 3) -> dict:
    """Throughput of each of ``sides`` (name -> :class:`Side`) in ``repeats`` windows of at
    least ``seconds`` wall seconds each, the sides alternating window by window (A B A B
    ...) so that a slow phase of a shared machine hits every side alike.

    Each side first runs one warm-up call (compilation, first allocations: not timed) and
    one calibration call, from which the number of calls per window is chosen; a window
    that ends sooner than ``seconds`` is topped up call by call, so every window lasts at
    least ``seconds``.  Returns name -> {"rates": units/s per window,
    "median", "min", "max", "calls_per_window", "window_s"}."""
    calls, states = {}, {}
    for name, side in sides.items():
        state = jax.block_until_ready(side.step(side.state))
        t = time.perf_counter()
        state = jax.block_until_ready(side.step(state))
        one = max(time.perf_counter() - t, 1e-6)
        calls[name], states[name] = max(1, math.ceil(seconds / one)), state
    rates = {name: [] for name in sides}
    window_s = {name: [] for name in sides}
    for _ in range(repeats):
        for name, side in sides.items():
            state = states[name]
            t = time.perf_counter()
            for _ in range(calls[name]):
                state = side.step(state)
            jax.block_until_ready(state)
            done = calls[name]
            # Calls after the calibration one often run faster; top the window up to length.
            while time.perf_counter() - t < seconds:
                state = jax.block_until_ready(side.step(state))
                done += 1
            dt = time.perf_counter() - t
            states[name] = state
            window_s[name].append(dt)
            rates[name].append(done * side.units / dt)
    return {
        name: {
            "rates": rates[name],
            "median": statistics.median(rates[name]),
            "min": min(rates[name]),
            "max": max(rates[name]),
            "calls_per_window": calls[name],
            "window_s": window_s[name],
        }
        for name in sides
    }


def fmt_rate(median: float, lo: float, hi: float) -> str:
    """``median [min-max]`` of a rate."""
    return f"{median:>10,.0f} [{lo:,.0f}-{hi:,.0f}]"


def env_side(env, params, boats: int, steps: int = 50, seed: int = 0) -> Side:
    """A :class:`Side` of ``steps`` full env steps (actuators, dynamics, obstacle motion,
    contact, lidar, observation, reward, auto-reset) of ``boats`` boats under one jitted
    ``lax.scan`` with uniform random actions; the state carries the env state, the key and
    a count of ended episodes (plus 1,000,000 for any non-finite observation or reward).
    Uses only the batch API (``reset_batch``, ``step_batch``)."""

    def run(carry):
        key, state, acc = carry
        key, k = jax.random.split(key)

        def body(c, k):
            state, acc = c
            ka, ks = jax.random.split(k)
            action = jax.random.uniform(ka, (boats, 2), minval=-1.0, maxval=1.0)
            obs, state, reward, term, trunc, info = env.step_batch(ks, state, action, params)
            bad = jnp.any(~jnp.isfinite(obs)) | jnp.any(~jnp.isfinite(reward))
            return (state, acc + jnp.sum(info["done"]) + 1_000_000 * bad), None

        (state, acc), _ = jax.lax.scan(body, (state, acc), jax.random.split(k, steps))
        return key, state, acc

    k0, k1 = jax.random.split(jax.random.key(seed))
    _, state = env.reset_batch(k0, boats, params)
    init = (k1, state, jnp.int32(0))
    t0 = time.perf_counter()
    compiled = jax.jit(run).lower(init).compile()
    return Side(compiled, init, boats * steps, time.perf_counter() - t0)


def bench_env(scenario: str, batch_sizes, steps: int = 50, seconds: float = 5.0, repeats: int = 3, pool_size: int = 64):
    """Throughput of the full env step (:func:`env_side`) at each number of boats:
    :func:`timed_windows` of ``seconds`` x ``repeats``, compile time apart."""
    from usv_jax.env import USVEnv

    env = USVEnv(scenario, pool_size=pool_size)
    params = env.default_params
    rows = []
    for B in batch_sizes:
        side = env_side(env, params, B, steps)
        r = timed_windows({"env": side}, seconds, repeats)["env"]
        acc = int(side.step(side.state)[2])
        if acc >= 1_000_000:
            raise RuntimeError(f"non-finite observation or reward at {B} boats")
        rows.append(
            {
                "boats": B,
                "boat_steps_per_s": r["median"],
                "boat_steps_per_s_range": [r["min"], r["max"]],
                "boat_steps_per_s_windows": r["rates"],
                "ms_per_step": 1e3 * B / r["median"],
                "compile_s": side.compile_s,
                "episodes_ended": acc,
            }
        )
    return rows


def train_side(
    algo_name: str, boats: int, scenario: str = "paper_simple", updates: int = 3, overrides=(), keep_metrics=False
):
    """A :class:`Side` of ``updates`` full training updates (rollout + learning) of
    ``algo_name``'s preset (plus ``overrides``, ``agent.field=value``) at ``boats`` boats,
    one seed, compiled ahead.  ``keep_metrics``: the updates' metrics are summed into the
    carried state, as the host loop keeps them, so that XLA cannot drop work only they
    need (the side's state is then ``(train state, sum)``).  Returns (side, compile
    seconds, algorithm, config)."""
    from usv_jax.agents.common import run_updates
    from usv_jax.training import config as C

    base = C.apply_overrides(C.preset(algo_name), list(overrides))
    agent = base.agent
    changes = {"num_boats": boats}
    if algo_name == "sac":
        changes["buffer_size"] = max(agent.buffer_size, 4 * boats * agent.rollout_len)
        changes["learning_starts"] = 0
    agent = dataclasses.replace(agent, **changes)
    # Long enough a nominal budget that no schedule reaches its end while timed.
    agent = dataclasses.replace(agent, total_steps=min(2**31 - 1, agent.steps_per_update * 100_000))
    cfg = dataclasses.replace(base, env=dataclasses.replace(base.env, scenario=scenario), agent=agent)
    env, env_params = cfg.env.make()
    algo = C.make_algorithm(cfg, env, env_params)
    state = jax.jit(algo.init)(jax.random.key(0))

    def updates_only(state):
        return run_updates(algo, state, updates)[0]

    def updates_and_metrics(carry):
        state, acc = carry
        state, metrics = run_updates(algo, state, updates)
        return state, acc + sum(jnp.sum(m) for m in jax.tree.leaves(metrics))

    step, state = (updates_and_metrics, (state, jnp.float32(0.0))) if keep_metrics else (updates_only, state)
    t0 = time.perf_counter()
    fn = jax.jit(step).lower(state).compile()
    compile_s = time.perf_counter() - t0
    return Side(fn, state, updates * algo.steps_per_update, compile_s), compile_s, algo, cfg


def bench_train(
    algos,
    batch_sizes,
    scenario: str = "paper_simple",
    updates: int = 3,
    seconds: float = 5.0,
    repeats: int = 3,
    overrides=(),
    ceiling: bool = False,
):
    """Training throughput: env steps per second of each algorithm's preset (plus
    ``overrides``) at each number of boats, one seed, ``updates`` updates per jitted call,
    compile time apart; :func:`timed_windows` of ``seconds`` x ``repeats``.  Each row also
    has the FLOPs per env step (``flop_bounds`` of one update; ``total`` with every
    ``cond`` at its cheapest branch, ``total_upper`` at its costliest), the GFLOP/s the
    lower count makes at the median rate and, with ``ceiling``, the fraction of the matmul
    ceiling it reaches.

    The ceiling is timed in windows that alternate with the training's (train, matmul,
    train, matmul, ...; :func:`timed_windows`), and the fraction is the median over the
    repeats of each training window's GFLOP/s over the matmul window's beside it: a shared
    host's slow phases (the same benchmark read 2x apart within an hour) then hit both
    sides of each ratio alike, where a ceiling measured once before the training did not."""
    from usv_jax.agents.common import run_updates
    from usv_jax.analysis.flops import flop_bounds

    rows = []
    matmul_shape = best_matmul_shape(min(1.0, seconds)) if ceiling else None  # no longer than a timed window
    for algo_name in algos:
        for B in batch_sizes:
            side, compile_s, algo, _ = train_side(algo_name, B, scenario, updates, overrides)
            one = lambda s, algo=algo: run_updates(algo, s, 1)[0]  # noqa: E731
            f, hi = flop_bounds(one, side.state)
            per_step = {k: f[k] / algo.steps_per_update for k in ("matmul", "elementwise", "total")}
            per_step["total_upper"] = hi["total"] / algo.steps_per_update  # every cond's costliest branch
            sides = {algo_name: side}
            if ceiling:
                sides["matmul"] = matmul_side(matmul_shape)
            windows = timed_windows(sides, seconds, repeats)
            r = windows[algo_name]
            gflops = r["median"] * per_step["total"] / 1e9
            fraction = None
            if ceiling:
                mm = windows["matmul"]
                ratios = [t * per_step["total"] / 1e9 / c for t, c in zip(r["rates"], mm["rates"])]
                fraction = {
                    "median": statistics.median(ratios),
                    "min": min(ratios),
                    "max": max(ratios),
                    "windows": ratios,
                    "matmul_shape": list(matmul_shape),
                    "matmul_gflops": mm["median"],
                    "matmul_gflops_range": [mm["min"], mm["max"]],
                    "matmul_gflops_windows": mm["rates"],
                }
            rows.append(
                {
                    "algo": algo_name,
                    "overrides": list(overrides),
                    "boats": B,
                    "steps_per_update": algo.steps_per_update,
                    "env_steps_per_s": r["median"],
                    "env_steps_per_s_range": [r["min"], r["max"]],
                    "env_steps_per_s_windows": r["rates"],
                    "window_s": r["window_s"],
                    "s_per_update": algo.steps_per_update / r["median"],
                    "compile_s": compile_s,
                    "flops_per_env_step": per_step,
                    "gflops": gflops,
                    "fraction_of_matmul_ceiling": fraction,
                }
            )
    return rows


def matmul_side(shape: tuple[int, int, int]) -> Side:
    """A :class:`Side` of f32 matmuls of an ``m x k`` by a ``k x n`` matrix (``shape`` =
    (m, k, n); ``units`` in GFLOP, so its rate is GFLOP/s).  Each call's result feeds the
    next, scaled so values stay bounded: a square shape is one matmul by a fixed matrix
    (2 m k n FLOP), another is that matmul and one by a fixed ``n x k`` matrix back to the
    input's shape (twice as many)."""
    m, k, n = shape
    x = jax.random.normal(jax.random.key(0), (m, k), jnp.float32)
    w = jax.random.normal(jax.random.key(1), (k, n), jnp.float32) / k**0.5
    if k == n:
        return Side(jax.jit(lambda y: y @ w), x, 2.0 * m * k * n / 1e9)
    back = jax.random.normal(jax.random.key(2), (n, k), jnp.float32) / n**0.5
    return Side(jax.jit(lambda y: (y @ w) @ back), x, 4.0 * m * k * n / 1e9)


# experiments/roofline.py's matmuls: square ones, and the networks' shape (a batch of 4096
# rows through a 192 -> 512 layer, as the LSTM's gates).
MATMUL_SHAPES = ((512, 512, 512), (1024, 1024, 1024), (2048, 2048, 2048), (4096, 192, 512))


def best_matmul_shape(seconds: float = 1.0) -> tuple[int, int, int]:
    """The matmul of :data:`MATMUL_SHAPES` that runs fastest here (one window of
    ``seconds`` each)."""
    rates = {sh: timed_windows({"mm": matmul_side(sh)}, seconds, 1)["mm"]["median"] for sh in MATMUL_SHAPES}
    return max(rates, key=rates.get)
