#!/usr/bin/env python
"""Reinforcement learning from the planner's behaviour-cloned students: LSTM-PPO started
from each student's parameters, with the COLREG reward and the imitation of that start,
validation suites only.

``colreg_dagger.py`` fits the LSTM-PPO network to the planning pilot's actions; fitted by
absolute error (``--loss l1``) its students hold their course in a stand-on encounter as
long as the planner does (the first drift at 31-33 m, the planner's 34.5 m) but pass
unsafe more often (collisions 0.12-0.24).  Behaviour cloning cannot learn what the teacher
never shows; PPO can.  Here each seed's student (``--students``: the run directory of
``colreg_dagger.py``, the parameters of ``--round``) is the start of an LSTM-PPO run
(``agent.init_policy``) on ``colreg_converging``, the study's env and COLREG reward as the
student's, with the kickstarting loss towards that frozen start (``agent.teacher=init_policy``,
weight ``--teacher-coef``, held: it falls by 1% over the run), so that RL keeps the
student's manners while it learns to pass clear.  The run's held-out evaluation is
``colreg_converging_val``; at the end the students before and after are evaluated on
``colreg_converging_val`` and ``colreg_mixed_val`` (50 episodes each, as
``colreg_dagger.py`` does) into ``--json``.  Restartable: a finished seed is kept, an
interrupted one resumes.

Pick rule, fixed before any run: a fine-tuned student is sailed on the test suites and
``imazu`` only if its passed-and-compliant episodes over both validation suites (mean
over seeds) beat the best learned students' so far (38.5 of 100, the kickstarted ones, until
variant q with ``--pick best`` reached 39.5 on 2026-12-23: the bar is now that).

Result (2026-12-23, 2-core AMD EPYC, 6-17 min per variant; experiments/COLREG_STUDY.md; files
in ``experiments/results/colreg/finetune/``): from the students' 21.5 of 100, the variants
below ended at 4.5-39.5.  The first above the bar of 38.5 was ``--log-std-init -3.0
--teacher-coef 5`` with ``env.end_on_violation=true`` (36.5) evaluated at each seed's best
in-run policy (``--pick best``): 39.5, so it was sailed on the test suites once (``imazu``:
12 and 15 cases passed, 11 and 12 compliantly, below the best learned policy's 21 and 14),
and 39.5 became the bar; the same with ``env.reward.colreg_cpa=1.0`` tied it (39.5).  The
deterministic policy's held-out success swings by 0.2-0.6 between evaluations 262k steps
apart in every variant, so the last iterate of two seeds does not rank them.

    python experiments/colreg_dagger.py --out runs/dagger_course180_l1 --steering course \
        --course-range-deg 180 --rounds 0 --updates 1000 --loss l1
    R=experiments/results/colreg/finetune
    F="python experiments/colreg_finetune.py --students runs/dagger_course180_l1 --steering course"
    F="$F --course-range-deg 180"
    $F --out runs/finetune_l1 --json $R/finetune_l1_a.json
    $F --log-std-init -1.6 --teacher-coef 5 --out runs/finetune_l1_b --json $R/finetune_l1_b.json
    $F --log-std-init -1.6 --teacher-coef 20 --out runs/finetune_l1_c --json $R/finetune_l1_c.json
    $F --log-std-init -1.6 --teacher-coef 5 --set agent.lr=1e-4 --out runs/finetune_l1_d --json $R/finetune_l1_d.json
    $F --log-std-init -1.6 --teacher-coef 5 --critic-warmup 0.1 --out runs/finetune_l1_e --json $R/finetune_l1_e.json
    $F --log-std-init -1.6 --teacher-coef 5 --total-steps 3e6 --out runs/finetune_l1_f --json $R/finetune_l1_f.json
    $F --log-std-init -1.6 --teacher colreg_pilot --teacher-coef 1 --total-steps 2e6 --out runs/finetune_l1_g \
        --json $R/finetune_l1_g.json
    $F --log-std-init -1.6 --teacher-coef 5 --set env.pool_size=1024 --out runs/finetune_l1_h \
        --json $R/finetune_l1_h.json
    $F --log-std-init -1.6 --teacher-coef 5 --pick best --test --out runs/finetune_l1_b_best \
        --json $R/finetune_l1_b_best.json

(the last, b with each seed's best in-run evaluation: 29.5; ``--test`` refused.)  A stronger
stand-on term (2026-12-23, tenth session: 23.5 and 23.0, collisions up to 0.52), and less
exploration noise, alone (33.5), with the stronger term (22.5), with imitation weight 1 (15.0)
and at -4.0 (5.0):

    $F --log-std-init -1.6 --teacher-coef 5 --set env.reward.colreg_stand_on=1.0 --out runs/finetune_l1_i \
        --json $R/finetune_l1_i.json
    $F --log-std-init -1.6 --teacher-coef 5 --set env.reward.colreg_stand_on=2.0 --out runs/finetune_l1_j \
        --json $R/finetune_l1_j.json
    $F --log-std-init -3.0 --teacher-coef 5 --out runs/finetune_l1_k --json $R/finetune_l1_k.json
    $F --log-std-init -3.0 --teacher-coef 5 --set env.reward.colreg_stand_on=1.0 --out runs/finetune_l1_l \
        --json $R/finetune_l1_l.json
    $F --log-std-init -3.0 --teacher-coef 1 --out runs/finetune_l1_m --json $R/finetune_l1_m.json
    $F --log-std-init -4.0 --teacher-coef 5 --out runs/finetune_l1_n --json $R/finetune_l1_n.json

Exploration noise correlated in time (AR(1), rho 0.9; 2026-12-23, eleventh session), at k's
noise (11.5) and at log-std -3.5 (4.5):

    $F --log-std-init -3.0 --teacher-coef 5 --set agent.noise_correlation=0.9 --out runs/finetune_l1_o \
        --json $R/finetune_l1_o.json
    $F --log-std-init -3.5 --teacher-coef 5 --set agent.noise_correlation=0.9 --out runs/finetune_l1_p \
        --json $R/finetune_l1_p.json

Every broken rule ending the training episode (``env.end_on_violation``, the same day), 1M
steps (36.5, the best fine-tuning) and 3M (28.0):

    $F --log-std-init -3.0 --teacher-coef 5 --set env.end_on_violation=true --out runs/finetune_l1_q \
        --json $R/finetune_l1_q.json
    $F --log-std-init -3.0 --teacher-coef 5 --set env.end_on_violation=true --total-steps 3e6 \
        --out runs/finetune_l1_r --json $R/finetune_l1_r.json
    $F --log-std-init -3.0 --teacher-coef 5 --set env.end_on_violation=true --pick best --test \
        --out runs/finetune_l1_q --json $R/finetune_l1_q_best.json

(the last evaluates q's runs again, each seed's best in-run evaluation: 39.5, so ``--test``
sailed the test suites and ``imazu``: 12 / 11 and 15 / 12 cases passed / compliant.)  q with
imitation weight 1 (37.0):

    $F --log-std-init -3.0 --teacher-coef 1 --set env.end_on_violation=true --out runs/finetune_l1_s \
        --json $R/finetune_l1_s.json

and b with the constraint (30.0):

    $F --log-std-init -1.6 --teacher-coef 5 --set env.end_on_violation=true --out runs/finetune_l1_t \
        --json $R/finetune_l1_t.json

q with the CPA term (39.5, and 39.5 with ``--pick best``: a tie with the bar, not sailed):

    $F --log-std-init -3.0 --teacher-coef 5 --set env.end_on_violation=true --set env.reward.colreg_cpa=1.0 \
        --out runs/finetune_l1_v --json $R/finetune_l1_v.json
    $F --log-std-init -3.0 --teacher-coef 5 --set env.end_on_violation=true --set env.reward.colreg_cpa=1.0 \
        --pick best --test --out runs/finetune_l1_v --json $R/finetune_l1_v_best.json

and at 2.0 (30.0, 32.0 with ``--pick best``), the same two commands with ``env.reward.colreg_cpa=2.0``,
``--out runs/finetune_l1_w`` and ``--json $R/finetune_l1_w.json`` / ``$R/finetune_l1_w_best.json``.

The planner's labels for 8 boats a step near a target (``agent.teacher_planner_boats``; 2026-12-24,
twelfth session), those nearest their target (22.0) and drawn at random among those near (16.5):

    $F --log-std-init -3.0 --teacher-coef 5 --set env.end_on_violation=true --set agent.teacher_planner_boats=8 \
        --out runs/finetune_l1_x --json $R/finetune_l1_x.json
    $F --log-std-init -3.0 --teacher-coef 5 --set env.end_on_violation=true --set agent.teacher_planner_boats=8 \
        --set agent.teacher_planner_pick=random --out runs/finetune_l1_y --json $R/finetune_l1_y.json

(with ``--pick best --test`` and ``--json $R/finetune_l1_{x,y}_best.json``: 36.5 and 32.5; ``--test`` refused.)

``--table FILE...`` prints the table rows of result files (the README's and
``experiments/COLREG_STUDY.md``'s).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pickle
import sys
import time

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import colreg_dagger  # noqa: E402
import colreg_study  # noqa: E402

from usv_jax import evaluation, runner  # noqa: E402
from usv_jax.agents import start_policy  # noqa: E402
from usv_jax.training.config import apply_overrides, to_dict  # noqa: E402
from usv_jax.training.runs import load_run, write_json  # noqa: E402

# Passed and compliant of 100 on the two validation suites: variant q with --pick best (the
# kickstarted students before it: 38.5).
BEST_SO_FAR = 39.5
TEST_FIGURES = ("success_rate", "collision_rate", "near_miss_rate", "compliance_rate", "passed_and_compliant")


def _episodes_of(suite: str) -> int:
    return 22 if suite == "imazu" else 50  # every Imazu case once


def test_figures(algo, params, cfg) -> dict:
    """Per seed, on each of the study's held-out test suites and ``imazu`` (22 cases, 50
    episodes elsewhere): the study's figures, and for ``imazu`` the cases passed and each
    case's verdicts."""
    out = {}
    for suite, _, _, per_seed in colreg_dagger.sail(algo, params, cfg, colreg_study.SUITES, _episodes_of):
        n = _episodes_of(suite)
        out[suite] = {k: [round(float(m[k]), 4) for m in per_seed] for k in TEST_FIGURES}
        out[suite]["passed"] = [int(round(m["passed_rate"] * n)) for m in per_seed]
        if suite == "imazu":
            out[suite]["cases"] = [
                [
                    {"case": i + 1, "passed": e["passed"], "compliant": e["compliant"]}
                    for i, e in enumerate(m["per_episode"])
                ]
                for m in per_seed
            ]
    return out


def students_figures(algo, starts, cfg, students_dir, round_, seeds) -> dict:
    """``colreg_dagger.evaluate`` of the students before fine-tuning, kept beside them
    (``students_eval_round<R>.json``) for the env configuration it was sailed with (the
    held-out one: training devices such as ``end_on_violation`` do not change it): every
    variant starts from the same students, and their evaluation takes minutes."""
    path = os.path.join(students_dir, f"students_eval_round{round_}.json")
    env = to_dict(dataclasses.replace(cfg, env=cfg.env.for_evaluation()))["env"]
    env = {k: v for k, v in env.items() if k != "reward"}  # no figure is a return
    key = {"seeds": seeds, "env": env}
    if os.path.exists(path):
        with open(path) as f:
            kept = json.load(f)
        if kept["key"] == json.loads(json.dumps(key)):
            return kept["figures"]
    figures = colreg_dagger.evaluate(algo, starts, cfg)
    write_json(path, {"key": key, "figures": figures})
    return figures


def table_rows(paths) -> str:
    """The README's table rows from result files: per suite the seeds' success / stand-on
    compliance and collisions, the passed-and-compliant mean, and the median range [m] of
    the first stand-on drift (the students' row from the first file, then each file's
    fine-tuned students)."""

    def two(xs):
        return ", ".join(f"{x:.2f}" for x in xs)

    def ranges(xs):
        return ", ".join("-" if x is None else f"{x:.1f}" for x in xs)

    rows = []
    for i, path in enumerate(paths):
        with open(path) as f:
            result = json.load(f)
        for who in (["students"] if i == 0 else []) + ["fine_tuned"]:
            r = result[who]
            c, m = r["colreg_converging_val"], r["colreg_mixed_val"]
            name = "the students (start)" if who == "students" else os.path.basename(path)
            rows.append(
                f"| {name} | {two(c['success_rate'])} / {two(c['compliance_stand_on'])} | {two(c['collision_rate'])} "
                f"| {two(m['success_rate'])} / {two(m['compliance_stand_on'])} | {two(m['collision_rate'])} "
                f"| {r['passed_and_compliant_mean']} | {ranges(c['stand_on_drift_range_median_m'])} m and "
                f"{ranges(m['stand_on_drift_range_median_m'])} m |"
            )
    return "\n".join(rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--students", help="the --out directory of colreg_dagger.py")
    ap.add_argument("--round", type=int, default=0, help="the DAgger round whose students start")
    ap.add_argument("--seeds", default="100,101", help="the students' seeds (colreg_dagger.py --seeds)")
    ap.add_argument("--steering", default="rudder", choices=("rudder", "course"), help="as the students'")
    ap.add_argument("--course-range-deg", type=float, default=90.0, help="as the students'")
    ap.add_argument("--total-steps", type=float, default=1e6, help="env steps per seed")
    ap.add_argument(
        "--teacher",
        default="init_policy",
        choices=("init_policy", "colreg_pilot"),
        help="whom the run also imitates (weight held): its frozen start, or the scripted pilot (the study kickstart)",
    )
    ap.add_argument("--teacher-coef", type=float, default=1.0, help="weight of the imitation")
    ap.add_argument("--log-std-init", type=float, default=-0.5, help="the exploration noise's log-std at the start")
    ap.add_argument("--critic-warmup", type=float, default=0.0, help="share of the run in which only the critic learns")
    ap.add_argument("--set", action="append", default=[], help="more overrides, e.g. agent.lr=1e-4")
    ap.add_argument(
        "--pick",
        default="last",
        choices=("last", "best"),
        help="which parameters of each run are evaluated: the last, or the best in-run evaluation on "
        "colreg_converging_val (the run's best/)",
    )
    ap.add_argument("--out", default="runs/finetune")
    ap.add_argument("--json", default="")
    ap.add_argument(
        "--test",
        action="store_true",
        help="also sail the test suites and imazu, if the pick rule allows (the fine-tuned students beat BEST_SO_FAR)",
    )
    ap.add_argument("--table", nargs="+", metavar="JSON", help="only print the table rows of these result files")
    args = ap.parse_args()
    if args.table:
        print(table_rows(args.table))
        return
    if not args.students:
        ap.error("--students is required (or --table)")
    seeds = [int(s) for s in args.seeds.split(",")]
    os.makedirs(args.out, exist_ok=True)
    base = colreg_dagger.config(None, args.steering, args.course_range_deg)
    t0 = time.time()
    starts, tuned, cfg = [], [], None
    for s in seeds:
        src = os.path.join(args.students, f"params_round{args.round}_seed{s}.pkl")
        if not os.path.exists(src):
            raise SystemExit(f"--students={args.students!r} has no {os.path.basename(src)}: run colreg_dagger.py first")
        with open(src, "rb") as f:
            params = pickle.load(f)[0]
        starts.append(params)
        start_file = os.path.join(args.out, f"start_seed{s}.msgpack")
        start_policy.save(start_file, params)
        cfg = apply_overrides(
            base,
            [
                f"agent.init_policy={start_file}",
                f"agent.teacher={args.teacher}",
                f"agent.teacher_coef={args.teacher_coef}",
                "agent.teacher_anneal=100",
                f"agent.total_steps={int(args.total_steps)}",
                f"agent.log_std_init={args.log_std_init}",
                f"agent.critic_warmup={args.critic_warmup}",
                f"seed={s}",
                "eval_suite=colreg_converging_val",
                "eval_every=4",
                *args.set,
            ],
        )
        run_dir = os.path.join(args.out, f"seed{s}")
        if not os.path.exists(os.path.join(run_dir, "summary.json")):
            resume = os.path.exists(os.path.join(run_dir, "config.json"))
            runner.train(cfg, run_dir, resume=resume, plots=False)
        if args.pick == "best":
            _, _, params_by_seed, _ = evaluation.best_params(run_dir)
        else:
            _, algo, state = load_run(run_dir)
            params_by_seed = algo.params_of(state)
        tuned.append(jax.tree.map(lambda x: np.asarray(x[0]), params_by_seed))
    from usv_jax.agents import ppo

    algo = ppo.make_algorithm(
        cfg.agent.replace(teacher="none", init_policy="", teacher_planner_boats=0), *cfg.env.make()
    )
    result = {
        "args": vars(args),
        "students": students_figures(algo, starts, cfg, args.students, args.round, seeds),
        "fine_tuned": colreg_dagger.evaluate(algo, tuned, cfg),
        "jax": jax.__version__,
        "elapsed_s": round(time.time() - t0, 1),
    }
    result["beats_best_so_far"] = result["fine_tuned"]["passed_and_compliant_mean"] > BEST_SO_FAR
    print({k: result[k]["passed_and_compliant_mean"] for k in ("students", "fine_tuned")}, flush=True)
    if args.json:
        write_json(args.json, result)
    if args.test:
        if not result["beats_best_so_far"]:
            raise SystemExit(
                f"not sailed on the test suites: {result['fine_tuned']['passed_and_compliant_mean']} "
                f"of 100 on the validation suites does not beat {BEST_SO_FAR}"
            )
        result["test"] = test_figures(algo, tuned, cfg)
        if args.json:
            write_json(args.json, result)


if __name__ == "__main__":
    main()
