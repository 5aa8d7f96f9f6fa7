#!/usr/bin/env python
"""Roofline numbers behind experiments/PERFORMANCE.md: FLOPs per environment step (XLA's
cost analysis of one compiled step: the whole env step, the lidar alone, the dynamics
alone, the LSTM actor-critic forward and forward+backward; XLA counts a loop body once, so
figures of code with loops inside, like the lidar's scan over obstacles, are lower bounds),
this machine's measured
matmul and elementwise ceilings, and the fraction of them the env and the LSTM-PPO
update reach at their measured throughput.

    python experiments/roofline.py --json experiments/results/roofline_cpu.json
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp

from usv_jax import machine
from usv_jax.agents.networks import LSTMActorCritic, policy_of
from usv_jax.bench import MATMUL_SHAPES, bench_env, bench_train, best_time
from usv_jax.dynamics.integrate import vessel_step
from usv_jax.sensors import lidar
from usv_jax.training import config as C


def flops(fn, *args):
    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    return float(cost.get("flops", float("nan"))), float(cost.get("bytes accessed", float("nan")))


def ceilings():
    out = {}
    # The shapes `usv-jax bench train --ceiling` picks from (squares, and the networks'
    # shape: a batch of 4096 rows through 128-wide layers).
    for m, k, n in MATMUL_SHAPES:
        x = jax.random.normal(jax.random.key(1), (m, k), jnp.float32)
        w = jax.random.normal(jax.random.key(2), (k, n), jnp.float32)
        t = best_time(jax.jit(lambda x, w: x @ w), x, w)
        out[f"matmul_{n}_gflops" if m == k == n else f"matmul_{m}x{k}x{n}_gflops"] = 2 * m * k * n / t / 1e9
    n = 1 << 24
    v = jax.random.normal(jax.random.key(3), (n,), jnp.float32)
    t = best_time(jax.jit(lambda v: v * 1.0001 + 0.5), v)
    out["elementwise_fma_gflops"] = 2 * n / t / 1e9
    out["elementwise_gbytes_per_s"] = 8 * n / t / 1e9  # read 4 B + write 4 B per element
    # In cache: 64k floats (256 kB) through 256 dependent FMAs each, the regime of the env
    # step's small per-boat arrays; the 64 MB case above is bound by memory bandwidth.
    small = v[: 1 << 16]
    fmas = jax.jit(lambda x: jax.lax.fori_loop(0, 256, lambda _, y: y * 0.999 + 0.001, x))
    t = best_time(fmas, small)
    out["in_cache_fma_gflops"] = 2 * 256 * small.size / t / 1e9
    t = best_time(jax.jit(lambda v: jnp.sin(v) * jnp.exp(-v * v)), v)
    out["transcendental_gelem_per_s"] = n / t / 1e9
    return out


def per_step_flops(boats=1024):
    env, params = C.EnvConfig(scenario="paper_complex").make()
    obs, state = env.reset_batch(jax.random.key(0), boats, params)
    action = jnp.zeros((boats, 2))
    env_f, env_b = flops(lambda s, a: env.step_batch(jax.random.key(1), s, a, params), state, action)
    obstacles = jax.tree.map(lambda a: a[0], env.pool)
    poses = jnp.stack([state.vessel.x, state.vessel.y, state.vessel.psi], -1)
    lidar_f, _ = flops(jax.vmap(lambda p: lidar.scan(p, obstacles, env.lidar)), poses)
    dist = params.disturbance
    dyn_f, _ = flops(
        jax.vmap(lambda v, a: vessel_step(v, a, params.vessel, dist, params.dt, params.substeps)), state.vessel, action
    )
    net = LSTMActorCritic(2, (128, 128, 128), 2, 128, 64)
    p = policy_of(net).init(jax.random.key(0), env.observation_size)
    carry = net.initialize_carry(boats)
    o = jnp.zeros((1, boats, env.observation_size))
    r = jnp.zeros((1, boats), bool)

    def fwd(p, o):
        _, pi, v = net.apply(p, carry, o, r)
        return pi.mode().sum() + v.sum()

    fwd_f, _ = flops(fwd, p, o)
    bwd_f, _ = flops(jax.grad(fwd), p, o)
    return {
        "boats": boats,
        "env_step": env_f / boats,
        "env_step_bytes": env_b / boats,
        "lidar": lidar_f / boats,
        "dynamics": dyn_f / boats,
        "lstm_ac_forward": fwd_f / boats,
        "lstm_ac_forward_backward": bwd_f / boats,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    m = machine.info()
    c = ceilings()
    f = per_step_flops()
    env_rate = bench_env("paper_complex", [4096], 50)[0]["boat_steps_per_s"]
    train_rate = bench_train(["lstm_ppo"], [1024], "paper_simple", 2)[0]["env_steps_per_s"]
    # LSTM-PPO per env step: one forward while collecting, then epochs x (forward + backward)
    # in the update (the preset: 2 epochs), plus the env step itself; RND adds two small MLPs.
    lstm_ppo_flops = f["env_step"] + f["lstm_ac_forward"] + 2 * f["lstm_ac_forward_backward"]
    matmul = max(v for k, v in c.items() if k.startswith("matmul"))
    result = {
        "machine": m,
        "ceilings": c,
        "flops_per_env_step": f,
        "env_boat_steps_per_s_4096": env_rate,
        "env_gflops_achieved": env_rate * f["env_step"] / 1e9,
        "env_fraction_of_in_cache_fma": env_rate * f["env_step"] / 1e9 / c["in_cache_fma_gflops"],
        "lstm_ppo_env_steps_per_s_1024": train_rate,
        "lstm_ppo_flops_per_env_step": lstm_ppo_flops,
        "lstm_ppo_gflops_achieved": train_rate * lstm_ppo_flops / 1e9,
        "lstm_ppo_fraction_of_matmul": train_rate * lstm_ppo_flops / 1e9 / matmul,
    }
    print(json.dumps(result, indent=2))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)


if __name__ == "__main__":
    main()
