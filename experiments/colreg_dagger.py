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

One in 8 episodes of every labelled set is held out, and each fit keeps the parameters that
erred least on those (early stopping; ``--stand-on-weight`` weighs the steps where own ship
stands on for a target beyond the extremis range).

Result (2026-12-22, 2-core AMD EPYC, 45 min; experiments/COLREG_STUDY.md): passed and
compliant of 100 after rounds 0, 1, 2: 20.5, 18.0, 11.0 (without early stopping, at commit
99df378: 19.5, 24.5, 16.0; round 0 with ``--stand-on-weight 10``: 18.0), stand-on
compliance 0.00-0.08, against 36-38.5 for the kickstarted students and 55 for the planner:
128 demonstrations are memorised, and the planner's labels on the student's states are
those of the plan it committed to on its own track, so DAgger rounds make it worse.  Three
times the labels (``--demos 384 --rounds 0``, the third tuning round's planner as teacher,
90,207 labelled steps, 43 min here; ``dagger_384_demos.json``): the imitation error falls
(held-out 0.021-0.023, on the planner's validation episodes 0.032-0.036) but the students
sail worse, 12.5 passed and compliant (success 0.74-0.78, near misses 0.46-0.66, stand-on
compliance 0.00-0.03): a small error per step still drifts off the planner's states
within an episode, so more of its own demonstrations do not close the gap.  Students that
steer a course (``--steering course``: the planner's labels are set courses,
``ColregPlanner(steering="course")``; 2026-12-23, 128 demonstrations, 20-22 min each):
17.0 with the course action's default 90 deg range (10% of the labels at its limit; the
planner itself keeps 55 sailed so, ``planner_course.json``) and 19.5 with
``--course-range-deg 180`` (where the planner sails as by rudder), stand-on compliance
0.00-0.04, against 17.0 steering the rudder with the same teacher: the students leave
their course in a stand-on encounter at 49-65 m (medians; 57-85 m by rudder), 10-25 m
before the teacher turns.  Fitted by absolute error (``--loss l1``, the labels' median; the
180 deg run's demonstrations): 21.5, stand-on compliance 0.14-0.16 on
``colreg_converging_val``, the first drift at 31-33 m as the teacher's, but more collisions;
with ``--updates 3000`` 16.0 (drift at 28 m, collisions 0.26-0.34).

    python experiments/colreg_dagger.py --out runs/dagger_es --updates 1000 \
        --json experiments/results/colreg/dagger.json
    python experiments/colreg_dagger.py --out runs/dagger_w10 --rounds 0 --updates 1000 --stand-on-weight 10 \
        --json experiments/results/colreg/dagger_stand_on_weight_10.json
    python experiments/colreg_dagger.py --out runs/dagger_fps384 --pool-size 384 --demos 384 --rounds 0 \
        --updates 1000 --json experiments/results/colreg/dagger_384_demos.json
    python experiments/colreg_dagger.py --out runs/dagger_rudder128 --rounds 0 --updates 1000 \
        --json experiments/results/colreg/dagger_rudder_128.json
    python experiments/colreg_dagger.py --out runs/dagger_course --steering course --rounds 0 --updates 1000 \
        --json experiments/results/colreg/dagger_course.json
    python experiments/colreg_dagger.py --out runs/dagger_course180 --steering course --course-range-deg 180 \
        --rounds 0 --updates 1000 --json experiments/results/colreg/dagger_course_180.json
    python experiments/colreg_dagger.py --out runs/dagger_course180_l1 --steering course --course-range-deg 180 \
        --rounds 0 --updates 1000 --loss l1 --json experiments/results/colreg/dagger_course_180_l1.json
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import colreg_standon  # noqa: E402
import colreg_study  # noqa: E402

from usv_jax import evaluation  # noqa: E402
from usv_jax.agents import ppo  # noqa: E402
from usv_jax.agents.colreg_planner import ColregPlanner  # noqa: E402
from usv_jax.agents.networks import policy_of  # noqa: E402
from usv_jax.training import imitation  # noqa: E402
from usv_jax.training.config import TrainConfig, apply_overrides  # noqa: E402
from usv_jax.training.runs import write_json  # noqa: E402

SETTING = "colreg_kickstart_held_converging"  # the study setting whose env and network the student has
SUITES = ("colreg_converging_val", "colreg_mixed_val")
HOLDOUT_EVERY = 8  # one episode in 8 of every labelled set is held out for early stopping
FIGURES = ("success_rate", "collision_rate", "near_miss_rate", "compliance_rate", "compliance_stand_on")


def config(pool_size: int | None, steering: str = "rudder", course_range_deg: float = 90.0) -> TrainConfig:
    """The study's LSTM-PPO run of :data:`SETTING` without its teacher, steering by
    ``steering``; ``pool_size``: the training pool's scenarios (None: the family's default)."""
    algo = "lstm_ppo"
    sets = colreg_study.piece_overrides(SETTING, algo)
    return apply_overrides(
        TrainConfig(),
        [
            f"env.scenario={colreg_study.train_scenario(SETTING)}",
            *sets,
            *colreg_study.HEADING_OBS,
            *([] if pool_size is None else [f"env.pool_size={pool_size}"]),
            f"env.steering={steering}",
            f"env.course_range_deg={course_range_deg}",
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


def split(demos, every: int = HOLDOUT_EVERY):
    """(episodes fitted, episodes held out): every ``every``-th episode is held out, for
    early stopping (training-pool scenarios all; the validation suites are never used)."""
    held = np.arange(demos.obs.shape[1]) % every == every - 1
    return demos.episodes(~held), demos.episodes(held)


def weigh_stand_on(demos, planner, weight: float):
    """``demos`` with each step weighted ``weight`` where some target in sight is latched
    stand-on or overtaken and still beyond the extremis range (where Rule 17(a) asks own
    ship to hold course and speed), 1 elsewhere; read from the observation, as the planner
    reads it."""
    from usv_jax.agents.colreg_pilot import read_targets
    from usv_jax.world import colreg

    def standing_on(obs):
        seen, ranges, _, _, kind, _ = read_targets(
            obs, planner.offset, planner.n_targets, planner.block, planner.range_max, planner.u0
        )
        stand = (kind == colreg.STAND_ON) | (kind == colreg.OVERTAKEN)
        return jnp.any(seen & stand & (ranges >= planner.cp.extremis_range))

    mask = np.asarray(jax.jit(jax.vmap(jax.vmap(standing_on)))(jnp.asarray(demos.obs)))
    return demos.replace(weight=np.where(mask, weight, 1.0).astype(np.float32))


def sail(algo, params, cfg, suites, episodes_of=lambda suite: 50):
    """Per suite: (suite, its eval env, each seed's episodes, each seed's summary) of the
    seeds' policy parameters ``params`` (a list, one tree per seed), all seeds in one
    program."""
    stacked = jax.tree.map(lambda *x: np.stack(x), *params)
    for suite in suites:
        env, env_params = cfg.env.make_eval(suite)
        episodes = evaluation.evaluate_params(algo, stacked, env, env_params, episodes_of(suite))
        yield suite, env, episodes, [evaluation.summarise(ep) for ep in episodes]


def evaluate(algo, params, cfg) -> dict:
    out = {}
    for suite, env, episodes, per_seed in sail(algo, params, cfg, SUITES):
        # Where each stand-on or overtaken encounter's heading first left Rule 17's 5 deg:
        # the range to the target then [m], median (the planner's own: 34.5 m and 41.6 m).
        drift = [
            [r["drift_range"] for r in colreg_standon.encounters(ep, env.colreg_params) if r["drift_range"] is not None]
            for ep in episodes
        ]
        out[suite] = {
            "stand_on_drift_range_median_m": [round(float(np.median(d)), 1) if d else None for d in drift],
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
    ap.add_argument("--updates", type=int, default=1000, help="Adam steps per round (at most, with early stopping)")
    ap.add_argument("--batch", type=int, default=32, help="episodes per Adam step")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument(
        "--loss", default="l2", choices=imitation.LOSSES, help="the imitation error fitted (l1: the labels' median)"
    )
    ap.add_argument(
        "--stand-on-weight",
        type=float,
        default=1.0,
        help="weight in the fit of the steps where own ship stands on for a target beyond the extremis range",
    )
    ap.add_argument("--eval-every", type=int, default=50, help="Adam steps between held-out measurements")
    ap.add_argument(
        "--steering",
        default="rudder",
        choices=("rudder", "course"),
        help="what the action's second entry commands, for the planner and the students alike (USVEnv steering)",
    )
    ap.add_argument(
        "--course-range-deg", type=float, default=90.0, help="with --steering course: the set course of action +1"
    )
    ap.add_argument("--seeds", default="100,101", help="network seeds (validation seeds, as the kickstart probes)")
    ap.add_argument(
        "--teacher",
        default="{}",
        help="JSON of ColregPlanner options over the tuned pick's, e.g. '{\"commit\": false}' (receding horizon)",
    )
    args = ap.parse_args()
    try:
        teacher = {**colreg_study.PLANNER_PICK["options"], **json.loads(args.teacher)}
    except (json.JSONDecodeError, TypeError) as e:
        ap.error(f"--teacher={args.teacher!r} is invalid: a JSON object of ColregPlanner options ({e})")
    if args.demos + args.rounds * args.dagger * len(args.seeds.split(",")) > args.pool_size:
        raise SystemExit(f"--pool-size={args.pool_size} is too small for the scenarios the rounds sail")
    os.makedirs(args.out, exist_ok=True)
    cfg = config(args.pool_size, args.steering, args.course_range_deg)
    env, env_params = cfg.env.make()
    planner = ColregPlanner.for_env(env, env_params, **teacher)
    policy = policy_of(ppo.actor_critic(cfg.agent, env.action_size, env.observation_size))
    algo = ppo.make_algorithm(cfg.agent, env, env_params)
    seeds = [int(s) for s in args.seeds.split(",")]
    rounds = []
    t0 = time.time()

    def label(name, indices, student=None, student_params=None):
        print(f"{name}: labelling {len(indices)} episodes ...", flush=True)
        demos = cached(
            os.path.join(args.out, f"{name}.pkl"),
            lambda: imitation.label_episodes(
                env, env_params, planner, indices, jax.random.key(0), student=student, student_params=student_params
            ),
        )
        return demos if args.stand_on_weight == 1.0 else weigh_stand_on(demos, planner, args.stand_on_weight)

    demos = label("demos_round0", np.arange(args.demos))
    # The planner's own demonstrations of the first validation suite, labelled once: the
    # students' imitation error on scenarios never fitted (reported, never used to pick).
    val_env, val_params = cfg.env.make_eval(SUITES[0])
    val_planner = ColregPlanner.for_env(val_env, val_params, **teacher)
    print(f"{SUITES[0]}: labelling the planner's 50 episodes ...", flush=True)
    val_demos = cached(
        os.path.join(args.out, "val_demos.pkl"),
        lambda: imitation.label_episodes(val_env, val_params, val_planner, np.arange(50), jax.random.key(0), chunk=50),
    )
    val_demos = jax.tree.map(jnp.asarray, val_demos)
    val_error = jax.jit(lambda p, d: imitation.error(policy, p, d))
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
            fit_part, held_part = split(data[i])
            p, losses, curve = imitation.fit(
                policy,
                start,
                fit_part,
                jax.random.key(seeds[i] + 1000 * r),
                args.updates,
                args.batch,
                args.lr,
                holdout=held_part,
                eval_every=args.eval_every,
                loss=args.loss,
            )
            return jax.tree.map(np.asarray, p), np.asarray(losses), curve

        out = [
            cached(
                os.path.join(args.out, f"params_round{r}_seed{s}.pkl"), lambda i=i, start=params[i]: fitted(i, start)
            )
            for i, s in enumerate(seeds)
        ]
        params = [p for p, _, _ in out]
        row = {
            "round": r,
            "labelled_steps": [d.steps for d in data],
            "loss_last_100": [round(float(np.mean(losses[-100:])), 5) for _, losses, _ in out],
            # (steps, held-out error) of the parameters kept: the least error on held-out episodes
            "held_out_best": [min(curve, key=lambda c: c[1]) if curve else None for _, _, curve in out],
            f"{SUITES[0]}_planner_demo_error": [round(float(val_error(p, val_demos)), 4) for p in params],
            **evaluate(algo, params, cfg),
            "elapsed_s": round(time.time() - t0, 1),
        }
        rounds.append(row)
        print(json.dumps(row), flush=True)
    best = max(rounds, key=lambda row: row["passed_and_compliant_mean"])
    result = {
        "args": vars(args),
        "teacher": teacher,
        "suites": SUITES,
        "rounds": rounds,
        "pick_round": best["round"],
        "jax": jax.__version__,
    }
    if args.json:
        write_json(args.json, result)


if __name__ == "__main__":
    main()
