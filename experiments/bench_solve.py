#!/usr/bin/env python
"""Seconds to a working policy: the wall time from starting ``usv-jax train`` to its first
held-out evaluation at or above ``--threshold`` (0.9) success on ``paper_simple``, one
seed, in a fresh process, compile included, per preset; side by side with SB3's PPO on
the same env.

Each preset is run as a user runs it (``usv-jax train --algo A --scenario paper_simple
--eval-every E``) in a subprocess whose output lines are time-stamped as they arrive; the
run is stopped at the first evaluation line at or above the threshold.  Three columns
per preset:

- ``baseline``: the code of ``--baseline`` (default ``0d50599``, the commit before the
  speed issue was filed), checked out into a git worktree, evaluating every chunk as the
  issue measured it (it had no compilation cache);
- ``cold``: this checkout with an empty compilation cache (what a first run costs);
- ``warm``: this checkout again with the cache the cold run filled (every later run).

SB3 (``stable_baselines3.PPO``, 8 envs, its defaults, 3 x 128 networks, our env through
:class:`usv_jax.env.wrappers.GymnasiumVectorEnv`) runs in its own subprocess too; every
``--sb3-eval-every`` env steps its policy's mean action (SB3's deterministic action,
clipped to the action box) is copied into a JAX function and evaluated on the same
held-out suite with the same evaluator as ours; its time is training seconds, evaluation
excluded (ours include it).  ``--to-end`` instead runs each preset of this checkout to the
end of its budget and also reports its final held-out success.  ``--seeds 0,1,2`` runs
every column once per seed (SB3 too, with its own seed) and reports the median over the
seeds (a seed that never got there counts as never); one seed's steps to 90% can differ by
several times from another's.  Needs the ``[bench]`` extra for SB3.

    python experiments/bench_solve.py --json experiments/results/bench_solve_cpu.json
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from commits import REPO, worktree  # noqa: E402

LINE = re.compile(r"([\d,]+) steps/seed.*eval success ([\d.]+)")


def run_train(argv, pythonpath: str, cwd: str, threshold: float, timeout: float, env_extra=None, to_end=False):
    """Run ``python -m usv_jax.cli train ARGV``; returns seconds and env steps at the first
    evaluation >= ``threshold`` (None if never), the last evaluation, and the wall time."""
    env = dict(os.environ, PYTHONPATH=pythonpath, **(env_extra or {}))
    t0 = time.perf_counter()
    p = subprocess.Popen(
        [sys.executable, "-m", "usv_jax.cli", "train", *argv],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        bufsize=1,
    )
    out = {"solved_s": None, "solved_env_steps": None, "last_eval": None, "evals": []}
    try:
        for line in p.stdout:
            now = time.perf_counter() - t0
            m = LINE.search(line)
            if m:
                steps, success = int(m.group(1).replace(",", "")), float(m.group(2))
                out["evals"].append([round(now, 2), steps, success])
                out["last_eval"] = success
                if success >= threshold and out["solved_s"] is None:
                    out["solved_s"], out["solved_env_steps"] = round(now, 2), steps
                    if not to_end:
                        break
            if now > timeout:
                break
    finally:
        p.kill()
        p.wait()
    out["wall_s"] = round(time.perf_counter() - t0, 2)
    return out


# ---------------------------------------------------------------- SB3 PPO (a worker process)
def sb3_worker(args):
    import jax
    import jax.numpy as jnp
    import torch
    from bench_peers import sb3_vec_env
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from usv_jax.agents.common import Algorithm
    from usv_jax.evaluation import make_evaluator
    from usv_jax.training import config as C

    cfg = C.EnvConfig(scenario=args.scenario)
    env, params = cfg.make()
    eval_env, eval_params = cfg.make_eval(args.scenario)

    def act(p, carry, obs, reset):
        x = obs
        for w, b in p["hidden"]:
            x = jnp.tanh(x @ w + b)
        return carry, jnp.clip(x @ p["out"][0] + p["out"][1], -1.0, 1.0)

    shim = Algorithm(None, None, act, lambda n: None, 0, 0, None)
    evaluate = make_evaluator(shim, eval_env, eval_params, args.episodes)

    def weights(policy):
        lin = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]

        def wb(m):
            return (jnp.asarray(m.weight.detach().numpy().T)[None], jnp.asarray(m.bias.detach().numpy())[None])

        return {"hidden": [wb(m) for m in lin], "out": wb(policy.action_net)}

    class Eval(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next, self.eval_s, self.t0 = args.sb3_eval_every, 0.0, time.perf_counter()

        def _on_step(self):
            if self.num_timesteps < self.next:
                return True
            self.next += args.sb3_eval_every
            t = time.perf_counter()
            success = float(np.mean(evaluate(weights(self.model.policy))[0]["success"]))
            self.eval_s += time.perf_counter() - t
            train_s = time.perf_counter() - self.t0 - self.eval_s
            print(json.dumps({"env_steps": self.num_timesteps, "train_s": train_s, "success": success}), flush=True)
            return success < args.threshold

    vec = sb3_vec_env(env, params, 8, seed=args.seed)
    model = PPO(
        "MlpPolicy", vec, policy_kwargs=dict(net_arch=dict(pi=[128] * 3, vf=[128] * 3)), device="cpu", seed=args.seed
    )
    # The copy must act exactly like SB3's own deterministic policy.
    obs = vec.reset()
    mine = act(jax.tree.map(lambda x: x[0], weights(model.policy)), None, jnp.asarray(obs), None)[1]
    np.testing.assert_allclose(np.asarray(mine), model.predict(obs, deterministic=True)[0], atol=1e-5)
    model.learn(total_timesteps=args.sb3_steps, callback=Eval())


def run_sb3(args, seed: int = 0):
    p = subprocess.run(
        [
            sys.executable,
            __file__,
            "--sb3-worker",
            "--seed",
            str(seed),
            "--scenario",
            args.scenario,
            "--threshold",
            str(args.threshold),
            "--sb3-steps",
            str(args.sb3_steps),
            "--sb3-eval-every",
            str(args.sb3_eval_every),
            "--episodes",
            str(args.episodes),
        ],
        capture_output=True,
        text=True,
        timeout=args.timeout * 4,
    )
    evals = [json.loads(line) for line in p.stdout.splitlines() if line.startswith("{")]
    solved = next((e for e in evals if e["success"] >= args.threshold), None)
    if p.returncode != 0 and not evals:
        raise RuntimeError(p.stderr[-2000:])
    return {
        "solved_train_s": None if solved is None else round(solved["train_s"], 2),
        "solved_env_steps": None if solved is None else solved["env_steps"],
        "evals": evals,
    }


def brief(run: dict) -> dict:
    return {k: v for k, v in run.items() if k != "evals"} if isinstance(run, dict) else run


def median_run(runs: list, key: str) -> dict:
    """The median over seeds of ``key`` and of the env steps with it (a seed that never got
    there counts as never: infinite), plus the lowest final evaluation."""
    times = [np.inf if r.get(key) is None else r[key] for r in runs]
    steps = [np.inf if r.get("solved_env_steps") is None else r["solved_env_steps"] for r in runs]
    t, n = float(np.median(times)), float(np.median(steps))
    lasts = [r["last_eval"] for r in runs if r.get("last_eval") is not None]
    return {
        key: round(t, 2) if np.isfinite(t) else None,
        "solved_env_steps": int(n) if np.isfinite(n) else None,
        "last_eval": min(lasts) if lasts else None,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algos", default="ppo,lstm_ppo,a2c,sac")
    ap.add_argument("--scenario", default="paper_simple")
    ap.add_argument("--threshold", type=float, default=0.9)
    ap.add_argument("--episodes", type=int, default=50, help="held-out episodes per evaluation")
    ap.add_argument("--eval-every", type=int, default=1, help="chunks between evaluations (this checkout)")
    ap.add_argument("--baseline", default="0d50599", help="commit to compare with ('' to skip)")
    ap.add_argument("--timeout", type=float, default=600.0, help="wall seconds per run before giving up")
    ap.add_argument("--to-end", action="store_true", help="run this checkout's presets to the end; final success")
    ap.add_argument("--sb3", action="store_true", help="also SB3 PPO")
    ap.add_argument("--sb3-steps", type=int, default=1_000_000)
    ap.add_argument("--sb3-eval-every", type=int, default=16_384)
    ap.add_argument("--seeds", default="0", help="comma-separated seeds; the tables give the median over them")
    ap.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)  # the SB3 worker's
    ap.add_argument("--sb3-worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    if args.sb3_worker:
        return sb3_worker(args)

    from usv_jax import machine

    m = machine.info()
    print(
        f"seconds to {args.threshold:.0%} held-out success on {args.scenario}; {machine.describe(m)}",
        flush=True,
    )
    rows = []
    base = worktree(args.baseline) if args.baseline else None
    seeds = [int(x) for x in args.seeds.split(",")]
    for algo in args.algos.split(","):
        per_seed = []
        for seed in seeds:
            run = {"seed": seed}
            with tempfile.TemporaryDirectory() as tmp:
                common = ["--algo", algo, "--scenario", args.scenario, "--eval-episodes", str(args.episodes)]
                common += ["--seed", str(seed)]
                if base is not None:
                    run["baseline"] = run_train(
                        [*common, "--eval-every", "1", "--out", os.path.join(tmp, "base")],
                        base,
                        base,
                        args.threshold,
                        args.timeout,
                        {"USV_JAX_CACHE": "0"},
                    )
                cache = {"USV_JAX_CACHE_DIR": os.path.join(tmp, "cache")}
                ours = [*common, "--eval-every", str(args.eval_every)]
                for name in ("cold", "warm"):  # the second run finds the cache the first one filled
                    out = [*ours, "--out", os.path.join(tmp, name)]
                    run[name] = run_train(out, REPO, REPO, args.threshold, args.timeout, cache, args.to_end)
            per_seed.append(run)
            print(json.dumps({"algo": algo, **{k: brief(v) for k, v in run.items()}}), flush=True)
        row = {"algo": algo, "seeds": seeds, "per_seed": per_seed}
        for name in ("baseline", "cold", "warm"):
            if name in per_seed[0]:
                row[name] = median_run([r[name] for r in per_seed], "solved_s")
        rows.append(row)
    sb3 = None
    if args.sb3:
        sb3_runs = [run_sb3(args, seed) for seed in seeds]
        for seed, r in zip(seeds, sb3_runs):
            print(json.dumps({"sb3_ppo": {"seed": seed, **brief(r)}}), flush=True)
        sb3 = {**median_run(sb3_runs, "solved_train_s"), "seeds": seeds, "per_seed": sb3_runs}

    def s(r, key="solved_s"):
        return "never" if r is None or r.get(key) is None else f"{r[key]:.1f} s ({r['solved_env_steps']:,} steps)"

    print(
        f"\nmedian over seeds {args.seeds}\n"
        f"{'preset':>9} | {'baseline ' + args.baseline:>28} | {'cold cache':>26} | {'warm cache':>26}"
        + (" | final success" if args.to_end else "")
    )
    for r in rows:
        print(
            f"{r['algo']:>9} | {s(r.get('baseline')):>28} | {s(r['cold']):>26} | {s(r['warm']):>26}"
            + (f" | {r['warm']['last_eval']}" if args.to_end else "")
        )
    if sb3:
        print(f"{'SB3 PPO':>9} | {s(sb3, 'solved_train_s'):>28} (training seconds, evaluation excluded)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                {
                    "benchmark": "solve",
                    "scenario": args.scenario,
                    "threshold": args.threshold,
                    "baseline": args.baseline,
                    "machine": m,
                    "rows": rows,
                    "sb3_ppo": sb3,
                },
                f,
                indent=2,
            )


if __name__ == "__main__":
    main()
