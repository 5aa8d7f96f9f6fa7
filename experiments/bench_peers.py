#!/usr/bin/env python
"""Side-by-side training throughput on our env, one process, same machine:

- our LSTM-PPO vs sb3-contrib ``RecurrentPPO`` (``MlpLstmPolicy``) stepping the same boats
  through :class:`usv_jax.env.wrappers.GymnasiumVectorEnv` and a small SB3 ``VecEnv`` shim;
- our PPO and SAC vs rejax's PPO and SAC on the same env through a gymnax-style adapter.

Matched settings: the same number of boats, rollout length, epochs, minibatches,
network sizes (LSTM 128 in front of 3 x 128 heads; MLPs 3 x 128), and for SAC the same
gradient steps per environment step and batch size.  Each side runs whole training
iterations (collect + learn); compile (ours, rejax) or set-up (SB3) is excluded by timing
iterations after a first, warm-up one.  Needs the ``[bench]`` extra::

    pip install -e ".[bench]"
    python experiments/bench_peers.py --json experiments/results/bench_peers_cpu.json
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from usv_jax import machine
from usv_jax.bench import bench_train
from usv_jax.training import config as C

ROLLOUT, EPOCHS, MINIBATCHES, HIDDEN, LSTM = 32, 2, 4, 128, 128


def make_env(scenario):
    return C.EnvConfig(scenario=scenario).make()


# ---------------------------------------------------------------- SB3 RecurrentPPO
def sb3_recurrent_ppo(scenario, boats, iterations):
    import torch
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import VecEnv

    from usv_jax.env.wrappers import GymnasiumVectorEnv

    class Shim(VecEnv):
        """SB3's VecEnv over our gymnasium vector env (all boats in one jitted step)."""

        def __init__(self, venv):
            self.venv = venv
            super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

        def reset(self):
            return self.venv.reset()[0]

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            obs, reward, terminated, truncated, info = self.venv.step(self._actions)
            done = terminated | truncated
            infos = [{} for _ in range(self.num_envs)]
            for i in np.nonzero(done)[0]:
                infos[i] = {"terminal_observation": info["final_obs"][i], "TimeLimit.truncated": bool(truncated[i])}
            return obs, reward.astype(np.float32), done, infos

        def close(self):
            pass

        def get_attr(self, name, indices=None):
            return [getattr(self, name, None)] * self.num_envs

        def set_attr(self, name, value, indices=None):
            pass

        def env_method(self, name, *args, indices=None, **kwargs):
            return [None] * self.num_envs

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * self.num_envs

    env, params = make_env(scenario)
    vec = Shim(GymnasiumVectorEnv(env, params, num_envs=boats, seed=0))
    model = RecurrentPPO(
        "MlpLstmPolicy",
        vec,
        n_steps=ROLLOUT,
        batch_size=boats * ROLLOUT // MINIBATCHES,
        n_epochs=EPOCHS,
        learning_rate=5e-4,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.0,
        verbose=0,
        device="cpu",
        policy_kwargs=dict(
            lstm_hidden_size=LSTM,
            n_lstm_layers=1,
            shared_lstm=True,
            enable_critic_lstm=False,
            net_arch=dict(pi=[HIDDEN] * 3, vf=[HIDDEN] * 3),
        ),
    )
    steps = boats * ROLLOUT
    model.learn(total_timesteps=steps)  # warm-up iteration (set-up, first allocations)
    t = time.perf_counter()
    model.learn(total_timesteps=steps * iterations, reset_num_timesteps=False)
    dt = time.perf_counter() - t
    return {
        "env_steps_per_s": steps * iterations / dt,
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
    }


# ---------------------------------------------------------------- rejax PPO / SAC
class GymnaxUSV:
    """gymnax-style view of :class:`USVEnv` for rejax: ``step`` returns
    ``(obs, state, reward, done, info)`` with done = terminated or truncated (our env
    auto-resets inside ``step``, as gymnax's does)."""

    def __init__(self, env):
        self.env = env

    @property
    def default_params(self):
        return self.env.default_params

    def reset(self, key, params=None):
        return self.env.reset(key, params)

    def step(self, key, state, action, params=None):
        obs, state, reward, terminated, truncated, info = self.env.step(key, state, action, params)
        return obs, state, reward, terminated | truncated, {}

    def action_space(self, params=None):
        from gymnax.environments import spaces

        return spaces.Box(-1.0, 1.0, (self.env.action_size,), jnp.float32)

    def observation_space(self, params=None):
        from gymnax.environments import spaces

        return spaces.Box(-jnp.inf, jnp.inf, (self.env.observation_size,), jnp.float32)


def rejax_algo(name, scenario, boats, iterations):
    import rejax

    env, params = make_env(scenario)
    common = dict(
        env=GymnaxUSV(env),
        env_params=params,
        num_envs=boats,
        learning_rate=5e-4,
        agent_kwargs={"activation": "tanh" if name == "ppo" else "relu", "hidden_layer_sizes": (HIDDEN,) * 3},
        skip_initial_evaluation=True,
        total_timesteps=10**9,
        eval_freq=10**9,
    )
    if name == "ppo":
        algo = rejax.PPO.create(
            **common, num_steps=ROLLOUT, num_epochs=EPOCHS, num_minibatches=MINIBATCHES, max_grad_norm=0.5
        )
        steps = boats * ROLLOUT
    else:
        # Ours: 4 steps per boat, then 8 gradient steps of 512; rejax: one step per boat per
        # iteration, so 2 gradient steps of 512 keep the same updates per env step.
        algo = rejax.SAC.create(
            **common, num_epochs=2, batch_size=512, buffer_size=200_000, fill_buffer=0, hidden_layer_sizes=(HIDDEN,) * 3
        )
        steps = boats
        iterations *= ROLLOUT // 4 * 4  # comparable wall time per timed call
    ts = jax.jit(algo.init_state)(jax.random.key(0))
    run = jax.jit(lambda ts: jax.lax.fori_loop(0, iterations, lambda _, t: algo.train_iteration(t), ts))
    t0 = time.perf_counter()
    run = run.lower(ts).compile()
    compile_s = time.perf_counter() - t0
    ts = jax.block_until_ready(run(ts))
    t = time.perf_counter()
    jax.block_until_ready(run(ts))
    return {"env_steps_per_s": steps * iterations / (time.perf_counter() - t), "compile_s": compile_s}


def ours(algo, scenario, boats, updates):
    sets = ["agent.use_rnd=false"] if algo == "lstm_ppo" else []  # RecurrentPPO has no curiosity
    row = bench_train([algo], [boats], scenario, updates, overrides=sets)[0]
    return {"env_steps_per_s": row["env_steps_per_s"], "compile_s": row["compile_s"], "overrides": sets}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_simple")
    ap.add_argument("--boats", type=int, default=256)
    ap.add_argument("--iterations", type=int, default=2, help="timed training iterations per side")
    ap.add_argument("--only", default="lstm,ppo,sac", help="comparisons to run")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    only = set(args.only.split(","))
    rows = []

    def compare(what, ours_name, ours_fn, peer_name, peer_fn):
        a, b = ours_fn(), peer_fn()
        ratio = a["env_steps_per_s"] / b["env_steps_per_s"]
        rows.append(
            {
                "comparison": what,
                "boats": args.boats,
                "ours": ours_name,
                "ours_result": a,
                "peer": peer_name,
                "peer_result": b,
                "ratio": ratio,
            }
        )
        print(
            f"{what:<10} {args.boats:>6} boats | ours {a['env_steps_per_s']:>10,.0f} env-steps/s | "
            f"{peer_name} {b['env_steps_per_s']:>10,.0f} | ratio {ratio:6.1f}x",
            flush=True,
        )

    m = machine.info()
    print(f"side-by-side training throughput on {args.scenario}; jax {m['jax']}, {m['cpu']} ({m['cpu_count']} cores)")
    if "lstm" in only:
        compare(
            "LSTM-PPO",
            "usv_jax lstm_ppo",
            lambda: ours("lstm_ppo", args.scenario, args.boats, args.iterations),
            "sb3-contrib RecurrentPPO",
            lambda: sb3_recurrent_ppo(args.scenario, args.boats, args.iterations),
        )
    if "ppo" in only:
        compare(
            "PPO",
            "usv_jax ppo",
            lambda: ours("ppo", args.scenario, args.boats, args.iterations),
            "rejax PPO",
            lambda: rejax_algo("ppo", args.scenario, args.boats, args.iterations),
        )
    if "sac" in only:
        compare(
            "SAC",
            "usv_jax sac",
            lambda: ours("sac", args.scenario, args.boats, args.iterations * 8),
            "rejax SAC",
            lambda: rejax_algo("sac", args.scenario, args.boats, args.iterations),
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"benchmark": "peers", "scenario": args.scenario, "machine": m, "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
