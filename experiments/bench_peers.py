#!/usr/bin/env python
"""Side-by-side training throughput on our env, one process, same machine:

- our LSTM-PPO vs sb3-contrib ``RecurrentPPO`` (``MlpLstmPolicy``) stepping the same boats
  through :class:`usv_jax.env.wrappers.GymnasiumVectorEnv` and a small SB3 ``VecEnv`` shim;
- our PPO and SAC vs rejax's PPO and SAC on the same env through a gymnax-style adapter.

Matched settings: the same number of boats, rollout length, epochs, minibatches,
network sizes (LSTM 128 in front of 3 x 128 heads; MLPs 3 x 128), and for SAC our
study's recipe on both sides (one batched env step, then one gradient step of 1024
transitions: the same replay ratio and batch; tau 0.02).  Each side runs whole training
iterations (collect + learn), compile (ours, rejax) or set-up (SB3) apart: after a warm-up
call, :func:`usv_jax.bench.timed_windows` times windows of at least ``--seconds`` each,
``--repeats`` times, alternating ours and the peer, and reports the median and range,
and the median of the paired ratios (window i of ours over window i of the peer, which
ran back to back: a slow phase of a shared machine moves both alike).
Needs the ``[bench]`` extra::

    pip install -e ".[bench]"
    python experiments/bench_peers.py --boats 256,1024 --json experiments/results/bench_peers_cpu.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from usv_jax import machine
from usv_jax.bench import Side, fmt_rate, timed_windows, train_side
from usv_jax.training import config as C

ROLLOUT, EPOCHS, MINIBATCHES, HIDDEN, LSTM = 32, 2, 4, 128, 128
SAC_ITERATIONS = 32  # SAC iterations (one batched env step each) per timed call, on both sides


def make_env(scenario):
    return C.EnvConfig(scenario=scenario).make()


def sb3_vec_env(env, params, boats: int, seed: int = 0):
    """SB3's ``VecEnv`` over :class:`usv_jax.env.wrappers.GymnasiumVectorEnv` (all boats in
    one jitted step)."""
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

    return Shim(GymnasiumVectorEnv(env, params, num_envs=boats, seed=seed))


# ---------------------------------------------------------------- SB3 RecurrentPPO
def sb3_recurrent_ppo(scenario, boats):
    import torch
    from sb3_contrib import RecurrentPPO

    env, params = make_env(scenario)
    vec = sb3_vec_env(env, params, boats)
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

    def learn(model):
        model.learn(total_timesteps=steps, reset_num_timesteps=False)
        return model

    return Side(learn, model, steps), {"torch_threads": torch.get_num_threads(), "torch": torch.__version__}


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


def _check_hidden(train_state, name):
    """Fail loudly unless every hidden Dense layer of rejax's networks is HIDDEN wide: rejax
    takes the sizes from a different argument per algorithm and ignores a misplaced one."""
    widths = {
        leaf.shape[-1]
        for path, leaf in jax.tree_util.tree_leaves_with_path(train_state)
        if "kernel" in jax.tree_util.keystr(path) and leaf.ndim >= 2 and leaf.shape[-1] > 4
    }
    if widths != {HIDDEN}:
        raise RuntimeError(f"rejax {name}: hidden widths {sorted(widths)}, expected {HIDDEN}")


def rejax_algo(name, scenario, boats):
    import rejax

    env, params = make_env(scenario)
    common = dict(
        env=GymnaxUSV(env),
        env_params=params,
        num_envs=boats,
        agent_kwargs={"activation": "tanh" if name == "ppo" else "relu"},
        skip_initial_evaluation=True,
        total_timesteps=10**9,
        eval_freq=10**9,
    )
    if name == "ppo":
        # rejax's PPO reads the layer sizes from agent_kwargs ...
        algo = rejax.PPO.create(
            **common | {"agent_kwargs": {**common["agent_kwargs"], "hidden_layer_sizes": (HIDDEN,) * 3}},
            learning_rate=5e-4,
            num_steps=ROLLOUT,
            num_epochs=EPOCHS,
            num_minibatches=MINIBATCHES,
            max_grad_norm=0.5,
        )
        iterations, steps = 1, boats * ROLLOUT
    else:
        # rejax: one env step per boat, then num_epochs gradient steps of batch_size.
        # ... and its SAC from the top level (in agent_kwargs it is silently replaced by
        # (64, 64): the comparison before this check ran rejax's SAC at 2 x 64).
        algo = rejax.SAC.create(
            **common,
            hidden_layer_sizes=(HIDDEN,) * 3,
            learning_rate=3e-4,
            num_epochs=1,
            batch_size=1024,
            buffer_size=262_144,
            fill_buffer=0,
            polyak=0.98,
        )
        iterations = SAC_ITERATIONS
        steps = boats * iterations
    ts = jax.jit(algo.init_state)(jax.random.key(0))
    _check_hidden(ts, name)
    run = jax.jit(lambda ts: jax.lax.fori_loop(0, iterations, lambda _, t: algo.train_iteration(t), ts))
    t0 = time.perf_counter()
    run = run.lower(ts).compile()
    return Side(run, ts, steps), {"compile_s": time.perf_counter() - t0}


def ours_settings(algo, extra=()):
    """(overrides, updates per timed call) of our side of a comparison: the preset matched
    to the peer's settings."""
    sets = ["agent.use_rnd=false"] if algo == "lstm_ppo" else []  # RecurrentPPO has no curiosity
    sets += list(extra)
    if algo == "sac":
        sets += ["agent.grad_steps=1", "agent.batch_size=1024", "agent.rollout_len=1"]
    return sets, SAC_ITERATIONS if algo == "sac" else 1


def ours(algo, scenario, boats, extra=()):
    sets, updates = ours_settings(algo, extra)
    side, compile_s, _, _ = train_side(algo, boats, scenario, updates, overrides=sets)
    return side, {"compile_s": compile_s, "overrides": sets}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_simple")
    ap.add_argument("--boats", default="256,1024", help="comma-separated boat counts")
    ap.add_argument("--seconds", type=float, default=5.0, help="wall seconds per timed window (at least)")
    ap.add_argument("--repeats", type=int, default=3, help="timed windows per side")
    ap.add_argument("--only", default="lstm,ppo,sac", help="comparisons to run (lstm, ppo, ppo_rule, sac)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    only = set(args.only.split(","))
    rows = []

    def compare(what, boats, ours_name, ours_side, peer_name, peer_side):
        (a, a_info), (b, b_info) = ours_side, peer_side
        r = timed_windows({"ours": a, "peer": b}, args.seconds, args.repeats)
        ratio = r["ours"]["median"] / r["peer"]["median"]
        # Window i of ours and window i of the peer ran back to back, so their ratio cancels
        # the machine's slow drifts (another tenant, clock changes) that move both alike.
        paired = [a / b for a, b in zip(r["ours"]["rates"], r["peer"]["rates"])]
        rows.append(
            {
                "comparison": what,
                "boats": boats,
                "ours": ours_name,
                "ours_result": {**r["ours"], **a_info},
                "peer": peer_name,
                "peer_result": {**r["peer"], **b_info},
                "ratio": ratio,
                "paired_ratios": paired,
                "paired_ratio_median": statistics.median(paired),
            }
        )
        print(
            f"{what:<9} {boats:>5} boats | ours {fmt_rate(r['ours']['median'], r['ours']['min'], r['ours']['max'])}"
            f" | {peer_name} {fmt_rate(r['peer']['median'], r['peer']['min'], r['peer']['max'])}"
            f" | ratio {ratio:5.2f}x, paired {statistics.median(paired):5.2f}x [{min(paired):.2f}-{max(paired):.2f}]",
            flush=True,
        )

    m = machine.info()
    print(f"side-by-side training throughput on {args.scenario}; {machine.describe(m)}")
    print(f"env-steps/s, median [min-max] of {args.repeats} alternating windows of >= {args.seconds:g} s per side")
    # ppo_rule: our PPO with rejax's learning rule for time-outs (no V(final_obs) bootstrap),
    # i.e. the same work as rejax's PPO; "ppo" is the preset as users run it.
    comparisons = [
        ("lstm", "LSTM-PPO", "lstm_ppo", (), "sb3-contrib RecurrentPPO", sb3_recurrent_ppo),
        ("ppo", "PPO", "ppo", (), "rejax PPO", lambda sc, b: rejax_algo("ppo", sc, b)),
        (
            "ppo_rule",
            "PPO-nobs",
            "ppo",
            ("agent.bootstrap_timeouts=false",),
            "rejax PPO",
            lambda sc, b: rejax_algo("ppo", sc, b),
        ),
        ("sac", "SAC", "sac", (), "rejax SAC", lambda sc, b: rejax_algo("sac", sc, b)),
    ]
    for boats in [int(b) for b in args.boats.split(",")]:
        for key, what, algo, extra, peer_name, peer in comparisons:
            if key in only:
                compare(
                    what,
                    boats,
                    f"usv_jax {algo}" + "".join(f" {e}" for e in extra),
                    ours(algo, args.scenario, boats, extra),
                    peer_name,
                    peer(args.scenario, boats),
                )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                {
                    "benchmark": "peers",
                    "scenario": args.scenario,
                    "seconds_per_window": args.seconds,
                    "repeats": args.repeats,
                    "machine": m,
                    "rows": rows,
                },
                f,
                indent=2,
            )


if __name__ == "__main__":
    main()
