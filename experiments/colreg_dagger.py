#!/usr/bin/env python
"""A student of the planning pilot without labelling every rollout: behaviour cloning on
its demonstrations, then DAgger rounds (``usv_jax.training.imitation``), validation suites
only.

The planner (``usv_jax.agents.colreg_planner``, the pick of ``colreg_planner_tune.py``)
keeps the rules in more validation episodes than either pilot (55 of 100 against 44 and
51), but labels ~67 boat-steps/s here, so it cannot be the kickstart teacher of a
2M-step run (``bench_teachers.py``).  This script asks it for labels a few tens of
thousands of times instead:

- round 0: the planner sails one episode from each of the first ``--demos`` scenarios of
  the training pool of ``colreg_converging`` (``--pool-size`` scenarios, the study's env,
  with own heading against each encounter's entry in the target list, which the planner
  reads); the LSTM-PPO network (the study's ``lstm_ppo`` preset) is fitted to its actions
  (``--updates`` Adam steps on whole episodes);
- each DAgger round: every student sails one episode from each of ``--dagger`` further
  pool scenarios (the next ones, so each round brings new scenarios, in the student's
  states) with the planner labelling alongside; the labels join the data, and the student
  is fitted again from where it was.

After every round each seed's student is evaluated on ``colreg_converging_val`` and
``colreg_mixed_val`` (50 episodes each, the evaluator of every study run) and the figures
go to ``--out``/dagger.json; demonstrations and parameters are kept per round in
``--out``, so a rerun continues where it stopped.  The pick among rounds, fixed before the
run: the most passed-and-compliant episodes over both suites (mean over seeds), as in the
pilot and kickstart tuning; nothing here is evaluated on a test suite.

    python experiments/colreg_dagger.py --out runs/dagger --json experiments/results/colreg/dagger.json
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import sys
import time

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import colreg_study  # noqa: E402
import protocol  # noqa: E402

from usv_jax import evaluation  # noqa: E402
from usv_jax.agents import ppo  # noqa: E402
from usv_jax.agents.colreg_planner import ColregPlanner  # noqa: E402
from usv_jax.agents.networks import policy_of  # noqa: E402
from usv_jax.training import imitation  # noqa: E402
from usv_jax.training.config import TrainConfig, apply_overrides  # noqa: E402
from usv_jax.training.runs import write_json  # noqa: E402

SETTING = "colreg_kickstart_held_converging"  # the study setting whose env and network the student has
SUITES = ("colreg_converging_val", "colreg_mixed_val")
FIGURES = ("success_rate", "collision_rate", "near_miss_rate", "compliance_rate", "compliance_stand_on")


def config(pool_size: int) -> TrainConfig:
    algo = "lstm_ppo"
    study = protocol.study_overrides((algo,)) + colreg_study.TRAFFIC_ENV + colreg_study.REWARDS[SETTING]
    sets = protocol.sweep_config(algos=(algo,), overrides=study).overrides_for(algo)
    return apply_overrides(
        TrainConfig(),
        [
            f"env.scenario={colreg_study.train_scenario(SETTING)}",
            *sets,
            *colreg_study.HEADING_OBS,
            f"env.pool_size={pool_size}",
            "agent.teacher=none",
        ],
    )


def cached(path, make):
    if os.path.exists(path):
        with open(path, "rb") as f:
            return pickle.load(f)
    out = make()
    with open(path + ".tmp", "wb") as f:
        pickle.dump(out, f)
    os.replace(path + ".tmp", path)
    return out


def evaluate(algo, params, cfg) -> dict:
    out = {}
    for suite in SUITES:
        env, env_params = cfg.env.make_eval(suite)
        stacked = jax.tree.map(lambda *x: np.stack(x), *params)
        per_seed = [evaluation.summarise(ep) for ep in evaluation.evaluate_params(algo, stacked, env, env_params, 50)]
        out[suite] = {
            **{k: [round(float(m[k]), 4) for m in per_seed] for k in FIGURES},
            "passed_and_compliant": [m["passed_and_compliant"] for m in per_seed],
            "violations_stand_on": [m["violations"]["stand_on"] for m in per_seed],
        }
    out["passed_and_compliant_mean"] = float(
        np.mean([sum(out[s]["passed_and_compliant"][i] for s in SUITES) for i in range(len(params))])
    )
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/dagger")
    ap.add_argument("--json", default="")
    ap.add_argument("--pool-size", type=int, default=384)
    ap.add_argument("--demos", type=int, default=128, help="pool scenarios the planner sails in round 0")
    ap.add_argument("--dagger", type=int, default=64, help="pool scenarios per student per DAgger round")
    ap.add_argument("--rounds", type=int, default=2, help="DAgger rounds after round 0")
    ap.add_argument("--updates", type=int, default=2000, help="Adam steps per round")
    ap.add_argument("--batch", type=int, default=32, help="episodes per Adam step")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seeds", default="100,101", help="network seeds (validation seeds, as the kickstart probes)")
    args = ap.parse_args()
    if args.demos + args.rounds * args.dagger * len(args.seeds.split(",")) > args.pool_size:
        raise SystemExit(f"--pool-size={args.pool_size} is too small for the scenarios the rounds sail")
    os.makedirs(args.out, exist_ok=True)
    cfg = config(args.pool_size)
    env, env_params = cfg.env.make()
    planner = ColregPlanner.for_env(env, env_params, **colreg_study.PLANNER_PICK["options"])
    policy = policy_of(ppo.actor_critic(cfg.agent, env.action_size, env.observation_size))
    algo = ppo.make_algorithm(cfg.agent, env, env_params)
    seeds = [int(s) for s in args.seeds.split(",")]
    rounds = []
    t0 = time.time()

    def label(name, indices, student=None, student_params=None):
        print(f"{name}: labelling {len(indices)} episodes ...", flush=True)
        return cached(
            os.path.join(args.out, f"{name}.pkl"),
            lambda: imitation.label_episodes(
                env, env_params, planner, indices, jax.random.key(0), student=student, student_params=student_params
            ),
        )

    demos = label("demos_round0", np.arange(args.demos))
    data = [demos for _ in seeds]
    params = [policy.init(jax.random.key(s), env.observation_size) for s in seeds]
    next_index = args.demos
    for r in range(args.rounds + 1):
        if r > 0:
            for i, s in enumerate(seeds):
                idx = np.arange(next_index, next_index + args.dagger)
                next_index += args.dagger
                more = label(f"demos_round{r}_seed{s}", idx, (algo.act, algo.init_carry), params[i])
                data[i] = data[i].concatenate(more)

        def fitted(i, start, r=r):
            p, losses = imitation.fit(
                policy, start, data[i], jax.random.key(seeds[i] + 1000 * r), args.updates, args.batch, args.lr
            )
            return jax.tree.map(np.asarray, p), np.asarray(losses)

        out = [
            cached(
                os.path.join(args.out, f"params_round{r}_seed{s}.pkl"), lambda i=i, start=params[i]: fitted(i, start)
            )
            for i, s in enumerate(seeds)
        ]
        params = [p for p, _ in out]
        row = {
            "round": r,
            "labelled_steps": [d.steps for d in data],
            "loss_last_100": [round(float(np.mean(losses[-100:])), 5) for _, losses in out],
            **evaluate(algo, params, cfg),
            "elapsed_s": round(time.time() - t0, 1),
        }
        rounds.append(row)
        print(json.dumps(row), flush=True)
    best = max(rounds, key=lambda row: row["passed_and_compliant_mean"])
    result = {
        "args": vars(args),
        "suites": SUITES,
        "rounds": rounds,
        "pick_round": best["round"],
        "jax": jax.__version__,
    }
    if args.json:
        write_json(args.json, result)


if __name__ == "__main__":
    main()
