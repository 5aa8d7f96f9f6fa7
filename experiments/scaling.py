#!/usr/bin/env python
"""Throughput against the number of boats, and where one LSTM-PPO update's time goes.

- env only: ``bench_env`` (full env step, paper_complex) at each number of boats;
- training: ``bench_train`` (whole updates) of LSTM-PPO and PPO at each number of boats;
- breakdown of one LSTM-PPO update at ``--breakdown-boats``: env stepping alone (random
  actions), the rollout (env + policy forward + bookkeeping: log-probs, values, the
  truncation bootstrap), and the whole update; learning = update - rollout,
  bookkeeping = rollout - env - forward.

    python experiments/scaling.py --json experiments/results/scaling_cpu.json \
        --plot experiments/results/scaling_cpu.png
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp

from usv_jax import machine
from usv_jax.agents import ppo
from usv_jax.agents.networks import policy_of
from usv_jax.agents.rollout import collect, init_rollout
from usv_jax.bench import bench_env, bench_train, best_time
from usv_jax.training import config as C


def breakdown(boats, scenario="paper_simple"):
    cfg = C.apply_overrides(C.preset("lstm_ppo", env=C.EnvConfig(scenario=scenario)), [f"agent.num_boats={boats}"])
    env, params = cfg.env.make()
    agent = cfg.agent
    T = agent.rollout_len
    net = ppo.actor_critic(agent, env.action_size, env.observation_size)
    policy = policy_of(net)
    net_params = policy.init(jax.random.key(0), env.observation_size)
    rs = init_rollout(env, params, policy, jax.random.key(1), boats)

    def env_only(key):
        def body(state, k):
            ka, ks = jax.random.split(k)
            a = jax.random.uniform(ka, (boats, 2), minval=-1, maxval=1)
            return env.step_batch(ks, state, a, params)[1], None

        return jax.lax.scan(body, rs.env_state, jax.random.split(key, T))[0]

    def forward_only(obs):
        def body(carry, _):
            carry, pi, v = net.apply(net_params, carry, obs[None], jnp.zeros((1, boats), bool))
            return carry, v.sum()

        return jax.lax.scan(body, net.initialize_carry(boats), None, T)[1]

    t_env = best_time(jax.jit(env_only), jax.random.key(2), repeats=3)
    t_fwd = best_time(jax.jit(forward_only), rs.obs, repeats=3)
    t_roll = best_time(
        jax.jit(lambda r: collect(env, params, policy, net_params, r, T, agent.reward_scale, agent.gamma)[1]),
        rs,
        repeats=3,
    )
    algo = ppo.make_algorithm(agent, env, params)
    state = jax.jit(algo.init)(jax.random.key(3))
    t_upd = best_time(jax.jit(lambda s: algo.update(s)[0]), state, repeats=3)
    steps = boats * T
    return {
        "boats": boats,
        "rollout_len": T,
        "env_s": t_env,
        "policy_forward_s": t_fwd,
        "rollout_s": t_roll,
        "update_s": t_upd,
        "learning_s": t_upd - t_roll,
        "bookkeeping_s": t_roll - t_env - t_fwd,
        "env_steps_per_s": steps / t_upd,
        "note": "RND on (the preset); forward timed on a fixed obs",
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env-boats", default="1,16,64,256,1024,4096,16384")
    ap.add_argument("--train-boats", default="64,256,1024,4096,16384")
    ap.add_argument("--breakdown-boats", type=int, default=1024)
    ap.add_argument("--json", default=None)
    ap.add_argument("--plot", default=None)
    args = ap.parse_args()
    env_rows = bench_env("paper_complex", [int(b) for b in args.env_boats.split(",")], 50, repeats=2)
    for r in env_rows:
        print(f"env   {r['boats']:>6} boats {r['boat_steps_per_s']:>10,.0f} boat-steps/s", flush=True)
    train_rows = []
    for algo in ("lstm_ppo", "ppo"):
        for b in (int(x) for x in args.train_boats.split(",")):
            row = bench_train([algo], [b], "paper_simple", 1)[0]
            train_rows.append(row)
            print(f"train {algo:>8} {b:>6} boats {row['env_steps_per_s']:>10,.0f} env-steps/s", flush=True)
    bd = breakdown(args.breakdown_boats)
    print(json.dumps(bd, indent=1))
    result = {"machine": machine.info(), "env": env_rows, "train": train_rows, "breakdown": bd}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.5, 4.2), dpi=130)
        ax.plot([r["boats"] for r in env_rows], [r["boat_steps_per_s"] for r in env_rows], "o-", label="env step only")
        for algo, name in (("lstm_ppo", "LSTM-PPO training"), ("ppo", "PPO training")):
            rows = [r for r in train_rows if r["algo"] == algo]
            ax.plot([r["boats"] for r in rows], [r["env_steps_per_s"] for r in rows], "s-", label=name)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("boats")
        ax.set_ylabel("env steps per second")
        m = result["machine"]
        ax.set_title(f"{m['cpu']} ({m['cpu_count']} cores), JAX {m['jax']} {m['backend']}", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.plot)


if __name__ == "__main__":
    main()
