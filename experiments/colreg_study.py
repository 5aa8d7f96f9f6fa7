#!/usr/bin/env python
"""Traffic results: the four algorithms, with the comparison study's recipes
(``protocol.py``: its budget, constant learning rates and tuned picks), trained on
``colreg_mixed`` (2-3 target vessels in random head-on, crossing and overtaking
encounters), 5 seeds each, once with the paper's reward and once with the COLREG terms
added; every run evaluated on the held-out suites ``colreg_headon``, ``colreg_crossing``,
``colreg_overtaking``, ``colreg_mixed`` (50 scenarios each) and ``imazu`` (the 22 cases,
never trained on).  Every run observes each lidar ray's obstacle velocity
(``env.ray_velocity=true``), since the targets move.  One setting,
``colreg_kickstart_held_converging``, trains on ``colreg_converging`` instead (1-3 targets
that all meet own ship at one point at one time; :data:`PIECE_SCENARIO`).

The COLREG weights (``COLREG_REWARD``) are the pick of ``colreg_tune.py``, which chose
them on the validation suite ``colreg_mixed_val`` with 2 other seeds (its docstring has
the search and the history of the terms; ``results/colreg/tuning.json`` the numbers).
The stand-on term exists because the first piece (PPO, paper reward) had stand-on
compliance 0.0 on the validation suites and the reward had no term for Rule 17; the
terms' first form (on the yaw rate) left it at 0.0, and its pieces are kept under
``results/colreg/started_at_rest/colreg_yaw_rate/`` for the record, outside the table
(with every piece trained before traffic episodes started under way).

Restartable in pieces: each (reward, algorithm) is one sweep directory under ``--out``
(``OUT/REWARD/ALGO``); a finished one has its summaries and evaluations copied into ``experiments/results/colreg/``
(in the repo), and a piece found there is not trained again.  Then the table
(``colreg.md``, ``colreg.json``: IQM over seeds with 95% stratified-bootstrap intervals,
and every per-seed value) and the Imazu figure (``imazu_tracks.png``: the tracks of the
policy with most Imazu cases passed and compliant) are written there.

    python experiments/colreg_study.py --out runs/colreg [--algos ppo] [--rewards paper]
    python experiments/colreg_study.py --table-only   # the table of the pieces finished so far

Every call writes the table of every finished piece in ``--results``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import protocol  # noqa: E402
from ablations import fmt  # noqa: E402  an interval cell, as in the ablation tables

from usv_jax.agents import colreg_pilot  # noqa: E402
from usv_jax.analysis import stats  # noqa: E402
from usv_jax.sweep import run_dir, sweep  # noqa: E402
from usv_jax.training.runs import read_json, write_json  # noqa: E402

SCENARIO = "colreg_mixed"
ALGOS = ("ppo", "lstm_ppo", "a2c", "sac")
SEEDS = 5
TUNING = os.path.join(os.path.dirname(__file__), "results", "colreg", "tuning.json")


def reward_overrides(weights: dict) -> tuple:
    """``env.reward.<term>=<weight>`` overrides of COLREG weights (term -> weight)."""
    return tuple(f"env.reward.{k}={v}" for k, v in weights.items())


def env_overrides(options: dict) -> tuple:
    """``env.<option>=<value>`` overrides of USVEnv options (name -> value)."""
    return tuple(f"env.{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in options.items())


PICK = read_json(TUNING)["pick"] if os.path.exists(TUNING) else None
# The overrides of the COLREG weights ``colreg_tune.py`` picked (none: no COLREG pieces).
COLREG_REWARD = () if PICK is None or not PICK.get("weights") else reward_overrides(PICK["weights"])
# Kickstarting: PPO's loss plus the imitation of the scripted COLREG pilot
# (``usv_jax.agents.colreg_pilot``) on the policy's own observations, weighted 1 at the
# start and falling linearly to 0 at half the run (PPOConfig's defaults, chosen before any
# run, not tuned); PPO and LSTM-PPO only.
KICKSTART = ("agent.teacher=colreg_pilot",)
# The same imitation with its weight held (it falls by 1% over the run): chosen over the
# falling weight on colreg_mixed_val with seeds 100-101 (experiments/COLREG_STUDY.md):
# it falls by 1% over the run.
HELD_WEIGHT = ("agent.teacher_anneal=100",)
KICKSTART_HELD = (*KICKSTART, *HELD_WEIGHT)
KICKSTART_ALGOS = ("ppo", "lstm_ppo")
# The held imitation of a plan per training scenario (``usv_jax.agents.plan_teacher``: the
# scripted manoeuvre that ``imazu_feasibility.py --pool colreg_converging`` found to pass
# each scenario of the pool by the rules, an oracle that knows its scenario) in place of
# the pilot.
# (A path relative to the working directory, the repo's root, so that a run's config.json
# names the same file on another checkout.)
PLAN_TEACHER = os.path.relpath(
    os.path.join(os.path.dirname(__file__), "results", "colreg", "plan_teacher_colreg_converging.json")
)
KICKSTART_PLANS_HELD = ("agent.teacher=colreg_plans", f"agent.teacher_plans={PLAN_TEACHER}", *HELD_WEIGHT)
# The held imitation of the stand-on-first pilot (``colreg_pilot_rule17``).
RULE17_HELD = ("agent.teacher=colreg_pilot_rule17", *HELD_WEIGHT)
# With 8 epochs of 8 minibatches an update and Rule 17(b)'s switch in the target list.
RULE17_HELD_EXTREMIS = (
    *RULE17_HELD,
    "agent.epochs=8",
    "agent.minibatches=8",
    "env.target_obs=ais_encounter_heading_cpa_extremis",
)
# With the imitation weighted 10 times on the steps where own ship stands on.
RULE17_HELD_EXTREMIS_SOW = (*RULE17_HELD_EXTREMIS, "agent.teacher_stand_on_weight=10")
# 512 training scenarios for 4M env steps per seed (the override wins over the sweep's budget).
POOL512_4M = ("env.pool_size=512", "agent.total_steps=4000000")
REWARDS = {
    "paper": (),
    "colreg": COLREG_REWARD,
    "colreg_kickstart": COLREG_REWARD + KICKSTART,
    "colreg_kickstart_held": COLREG_REWARD + KICKSTART_HELD,
    "colreg_kickstart_held_converging": COLREG_REWARD + KICKSTART_HELD,
    # The same with the pilot and the student steering a course (chosen over the rudder on
    # colreg_converging_val + colreg_mixed_val, seeds 100-101: colreg_kickstart_tune.py).
    "colreg_kickstart_held_converging_course": COLREG_REWARD + KICKSTART_HELD + ("env.steering=course",),
    "colreg_kickstart_plans_converging": COLREG_REWARD + KICKSTART_PLANS_HELD,
    # The held imitation of the stand-on-first pilot (colreg_pilot_rule17) instead.
    "colreg_kickstart_held_converging_rule17": COLREG_REWARD + RULE17_HELD,
    # That imitation with 8 epochs of 8 minibatches and Rule 17(b)'s switch in the target
    # list: the first setting above the pick rule's bar on colreg_converging_val +
    # colreg_mixed_val, seeds 100-101 (43.0 passed and compliant of 100, the bar 39.5;
    # colreg_kickstart_tune.py).
    "colreg_kickstart_held_converging_extremis": COLREG_REWARD + RULE17_HELD_EXTREMIS,
    # That setting with the imitation weighted 10 times on the steps where own ship stands
    # on: above it on the same validation suites (45.0 against 43.0; colreg_kickstart_tune.py).
    "colreg_kickstart_held_converging_extremis_sow": COLREG_REWARD + RULE17_HELD_EXTREMIS_SOW,
    # That setting with half the training pool's give-way targets yielding (standing on then
    # pays in the return as well as in the imitation; the held-out suites never yield):
    # above it on the same validation suites (46.5 against 45.0; colreg_kickstart_tune.py).
    "colreg_kickstart_held_converging_extremis_sow_yield": COLREG_REWARD
    + RULE17_HELD_EXTREMIS_SOW
    + ("env.target_yield=0.5",),
    # The stand-on weight's setting trained on 512 scenarios instead of 64: above it over
    # four validation seeds (100-103: 47.0 against 46.25; colreg_kickstart_tune.py), the
    # first pick by the four-seed rule.
    "colreg_kickstart_held_converging_extremis_sow_pool512": COLREG_REWARD
    + RULE17_HELD_EXTREMIS_SOW
    + ("env.pool_size=512",),
    # That setting trained for 4M env steps per seed instead of the study's 2M (the override
    # wins over the sweep's budget): above it over the four validation seeds (47.5 against
    # 47.0; colreg_kickstart_tune.py --field agent.total_steps).
    "colreg_kickstart_held_converging_extremis_sow_pool512_4m": COLREG_REWARD + RULE17_HELD_EXTREMIS_SOW + POOL512_4M,
    # That setting with the stand-on-first pilot waiting for a target to give way to until
    # it is within 20 m (colreg_pilot_rule17_late; the later override wins): above it over
    # the four validation seeds (49.25 against 47.5; colreg_kickstart_tune.py --field agent.teacher).
    "colreg_kickstart_held_converging_extremis_sow_pool512_4m_late": COLREG_REWARD
    + RULE17_HELD_EXTREMIS_SOW
    + POOL512_4M
    + ("agent.teacher=colreg_pilot_rule17_late",),
    # That setting with the late pilot seeking the goal only on courses that pass every
    # target ahead 25 m off (colreg_pilot_rule17_late_clear): four validation seeds 50.25
    # against 49.25 (colreg_kickstart_tune.py --field agent.teacher).
    "colreg_kickstart_held_converging_extremis_sow_pool512_4m_late_clear": COLREG_REWARD
    + RULE17_HELD_EXTREMIS_SOW
    + POOL512_4M
    + ("agent.teacher=colreg_pilot_rule17_late_clear",),
}
# Settings probed on the validation suites and not picked (colreg_kickstart_tune.py): never
# trained as study pieces by default (``--rewards`` names them to train one anyway).
VALIDATION_ONLY = ("colreg_kickstart_plans_converging", "colreg_kickstart_held_converging_rule17")
# What each setting beyond the two rewards adds, for the table's header.
SETTING_NOTES = {
    "colreg_kickstart": "the COLREG terms and the imitation of the scripted COLREG pilot "
    "(`agent.teacher=colreg_pilot`, weight 1 falling to 0 at half the run)",
    "colreg_kickstart_held": "the same with the weight held (`agent.teacher_anneal=100`: it falls by 1% over the run)",
    "colreg_kickstart_held_converging": "the held imitation trained on `colreg_converging` "
    "(1-3 targets that all meet own ship at one point at one time)",
    "colreg_kickstart_held_converging_course": "the held imitation on `colreg_converging` with the action a set course "
    "(`env.steering=course`, the pilot's too)",
    "colreg_kickstart_plans_converging": "the held imitation on `colreg_converging` of a scripted plan per training "
    "scenario (`agent.teacher=colreg_plans`: the manoeuvre a search found to pass that scenario by the rules)",
    "colreg_kickstart_held_converging_rule17": "the held imitation on `colreg_converging` of the stand-on-first "
    "pilot (`agent.teacher=colreg_pilot_rule17`)",
    "colreg_kickstart_held_converging_extremis": "that imitation with 8 epochs of 8 minibatches an update and "
    "Rule 17(b)'s switch in the target list (`env.target_obs=ais_encounter_heading_cpa_extremis`)",
    "colreg_kickstart_held_converging_extremis_sow": "that setting with the imitation weighted 10 times on the "
    "steps where own ship stands on (`agent.teacher_stand_on_weight=10`)",
    "colreg_kickstart_held_converging_extremis_sow_yield": "that setting with half the training targets the rules "
    "ask to manoeuvre doing so (`env.target_yield=0.5`; never on the held-out suites)",
    "colreg_kickstart_held_converging_extremis_sow_pool512": "the stand-on weight's setting trained on 512 "
    "scenarios instead of 64 (`env.pool_size=512`)",
    "colreg_kickstart_held_converging_extremis_sow_pool512_4m": "that setting trained for 4,000,000 env steps "
    "per seed instead of 2,000,000 (`agent.total_steps=4000000`)",
    "colreg_kickstart_held_converging_extremis_sow_pool512_4m_late": "that setting with the pilot giving way "
    "only within 20 m of a target while it stands on for another (`agent.teacher=colreg_pilot_rule17_late`)",
    "colreg_kickstart_held_converging_extremis_sow_pool512_4m_late_clear": "that setting with the pilot seeking the "
    "goal only on courses that pass every target ahead 25 m off (`agent.teacher=colreg_pilot_rule17_late_clear`)",
}
# Pieces trained on another family than SCENARIO: ``colreg_converging`` (1-3 targets that
# all meet own ship at one point at one time, in random directions: the construction of
# the Imazu problems with its courses and speeds drawn at random, never its cases), with
# the held imitation's settings unchanged.
PIECE_SCENARIO = {
    "colreg_kickstart_held_converging": "colreg_converging",
    "colreg_kickstart_held_converging_course": "colreg_converging",
    "colreg_kickstart_plans_converging": "colreg_converging",
    "colreg_kickstart_held_converging_rule17": "colreg_converging",
    "colreg_kickstart_held_converging_extremis": "colreg_converging",
    "colreg_kickstart_held_converging_extremis_sow": "colreg_converging",
    "colreg_kickstart_held_converging_extremis_sow_yield": "colreg_converging",
    "colreg_kickstart_held_converging_extremis_sow_pool512": "colreg_converging",
    "colreg_kickstart_held_converging_extremis_sow_pool512_4m": "colreg_converging",
    "colreg_kickstart_held_converging_extremis_sow_pool512_4m_late": "colreg_converging",
    "colreg_kickstart_held_converging_extremis_sow_pool512_4m_late_clear": "colreg_converging",
}


def train_scenario(reward: str) -> str:
    """The family the pieces of ``reward`` train on."""
    return PIECE_SCENARIO.get(reward, SCENARIO)


def study_overrides(reward: str, algo: str) -> tuple:
    """The sweep overrides of ``reward``'s ``algo`` piece (``algo:field=value`` items unresolved)."""
    return protocol.study_overrides((algo,)) + TRAFFIC_ENV + REWARDS[reward]


def piece_overrides(reward: str, algo: str) -> list:
    """The overrides the study's sweep gives ``reward``'s ``algo`` piece, its
    ``algo:field=value`` items resolved: what a run outside the sweep passes to ``--set``."""
    return protocol.sweep_config(algos=(algo,), overrides=study_overrides(reward, algo)).overrides_for(algo)


# The pieces with a teacher, for KICKSTART_ALGOS only.
TEACHER_REWARDS = tuple(r for r, sets in REWARDS.items() if any(o.startswith("agent.teacher=") for o in sets))
# Target vessels move, so every study run also sees each ray's obstacle velocity, and the
# list of targets that the tuning picked (``env.target_obs``; "none" without a pick).
RAY_VELOCITY = ("env.ray_velocity=true",)
# Other env options of the pick (``rudder_only``) apply to both rewards' pieces.
TRAFFIC_ENV = (
    *RAY_VELOCITY,
    f"env.target_obs={'none' if PICK is None else PICK['target_obs']}",
    *env_overrides({} if PICK is None else PICK.get("env", {})),
)
SUITES = ("colreg_headon", "colreg_crossing", "colreg_overtaking", "colreg_mixed", "imazu")
METRICS = ("success_rate", "collision_rate", "near_miss_rate", "compliance_rate")
RESULTS = os.path.join(os.path.dirname(__file__), "results", "colreg")
KEPT = ("config.json", "summary.json", "eval_curve.csv", "metrics.csv")


def piece_dir(root: str, reward: str, algo: str) -> str:
    return run_dir(os.path.join(root, reward), train_scenario(reward), algo)


def train_piece(args, reward: str, algo: str, extra=()) -> str:
    """Train ``reward``'s ``algo`` piece under ``args.out``; ``extra``: overrides added to
    the study's (``keep_policies=true`` for colreg_checkpoints.py), none for the study."""
    # One sweep directory per piece: a sweep directory keeps one set of overrides, and the
    # pieces' overrides differ by algorithm.
    if reward != "paper" and not COLREG_REWARD:
        raise SystemExit(f"no COLREG weights: {TUNING} is missing or has no pick (see experiments/colreg_tune.py)")
    out = os.path.join(args.out, reward, algo)
    scenario = train_scenario(reward)
    cfg = protocol.sweep_config(
        algos=(algo,),
        scenarios=(scenario,),
        seeds=args.seeds,
        total_steps=int(args.total_steps),
        overrides=study_overrides(reward, algo) + tuple(extra),
    )
    sweep(cfg, out, verbose=not args.quiet, report=False)
    return run_dir(out, scenario, algo)


def evaluate_piece(src: str, dest: str, scenario: str = SCENARIO):
    """Every held-out suite of :data:`SUITES` (the Imazu one with tracks), into ``dest``;
    ``scenario``: the family the piece trained on (whose suite the sweep evaluated)."""
    from usv_jax import evaluation

    os.makedirs(dest, exist_ok=True)
    for f in KEPT:
        shutil.copy2(os.path.join(src, f), os.path.join(dest, f))
    for suite in SUITES:
        name = "eval.json" if suite == scenario else f"eval_{suite}.json"
        if not os.path.exists(os.path.join(src, name)):
            evaluation.evaluate(src, suite, episodes=22 if suite == "imazu" else 50, record=suite == "imazu")
        shutil.copy2(os.path.join(src, name), os.path.join(dest, f"eval_{suite}.json"))
    shutil.copy2(os.path.join(src, "eval_imazu_tracks.npz"), os.path.join(dest, "eval_imazu_tracks.npz"))


SCRIPTED = "scripted"  # the table's "reward" of the scripted pilots' rows
# The planning pilot (usv_jax.agents.colreg_planner), with the settings that
# colreg_planner_tune.py picked on the validation suites; it reads own heading against each
# encounter's entry, so its suites carry that target entry.
PLANNER = "colreg_planner"
# The result file of each round of colreg_planner_tune.py from the second on (the first
# round's, planner_tuning_round1.json, is superseded); the latest that has run picks.
PLANNER_ROUNDS = {
    2: os.path.join(RESULTS, "planner_tuning.json"),
    **{r: os.path.join(RESULTS, f"planner_tuning_round{r}.json") for r in (3, 4)},
}
PLANNER_TUNING = next(
    (PLANNER_ROUNDS[r] for r in sorted(PLANNER_ROUNDS, reverse=True) if os.path.exists(PLANNER_ROUNDS[r])),
    PLANNER_ROUNDS[2],
)
PLANNER_PICK = read_json(PLANNER_TUNING)["pick"] if os.path.exists(PLANNER_TUNING) else None
HEADING_OBS = ("env.target_obs=ais_encounter_heading",)
# The table's (reward, algorithm) cells of the scripted pilots: every named one, and the
# planner once it has been tuned.
PILOTS = tuple((SCRIPTED, name) for name in colreg_pilot.PILOTS) + (((SCRIPTED, PLANNER),) if PLANNER_PICK else ())


def pilot_eval_env(suite: str, extra=()):
    """(env, params) of held-out ``suite`` with the study's observation (and the ``extra``
    overrides, ``env.x=y``), for a scripted pilot."""
    from usv_jax.training.config import TrainConfig, apply_overrides

    cfg = apply_overrides(TrainConfig(), [f"env.scenario={SCENARIO}", *TRAFFIC_ENV, *extra])
    return cfg.env.make_eval(suite)


def scripted_pilot(name: str, env, params):
    """The scripted pilot ``name`` (of ``usv_jax.agents.colreg_pilot.PILOTS``, or
    :data:`PLANNER`) for ``env``."""
    if name == PLANNER:
        from usv_jax.agents.colreg_planner import ColregPlanner

        return ColregPlanner.for_env(env, params, **PLANNER_PICK["options"])
    return colreg_pilot.ColregPilot.named(name, env, params)


def evaluate_pilot(dest: str, name: str):
    """The scripted COLREG pilot ``name`` (:func:`scripted_pilot`; deterministic: one
    "seed") on every suite of :data:`SUITES`, with the study's observation, into ``dest``."""
    from usv_jax import evaluation

    os.makedirs(dest, exist_ok=True)
    for suite in SUITES:
        env, params = pilot_eval_env(suite, HEADING_OBS if name == PLANNER else ())
        n = 22 if suite == "imazu" else 50
        pilot = scripted_pilot(name, env, params)
        record = suite == "imazu"
        (episodes,) = evaluation.evaluate_params(pilot, {"unused": jnp.zeros(1)}, env, params, n, record=record)
        evaluation.report([episodes], env, suite, dest, suffix=f"_{suite}")


def per_seed(dest: str, suite: str) -> dict:
    seeds = read_json(os.path.join(dest, f"eval_{suite}.json"))["per_seed"]
    out = {m: np.array([s[m] for s in seeds], float) for m in METRICS}
    if suite == "imazu":
        out["passed"] = np.array([sum(e["passed"] for e in s["per_episode"]) for s in seeds], float)
        out["passed_and_compliant"] = np.array([s["passed_and_compliant"] for s in seeds], float)
    return out


def _cell(values, cells, metric, spec):
    """A table cell: the IQM with its interval, or a lone run's value (the scripted pilot)."""
    v = values[metric]
    return format(v[0], spec) if len(v) == 1 else fmt(cells[metric], spec)


def write_table(pieces, args):
    rows, lines = (
        [],
        [
            "# Traffic: COLREG encounters and the Imazu problems",
            "",
            "Written by `python experiments/colreg_study.py` (any call; `--table-only` trains nothing), "
            "with the finished pieces " + ", ".join(f"{reward} {algo}" for reward, algo, _ in pieces),
            f"(its docstring has the protocol): each piece trained on `{SCENARIO}` (but "
            + ", ".join(f"`{r}`: on `{f}`" for r, f in PIECE_SCENARIO.items())
            + f"), {args.seeds} seeds x",
            f"{int(args.total_steps):,} env steps, with the paper's reward"
            + (
                " or with the COLREG terms added (`" + "`, `".join(COLREG_REWARD) + "`)"
                if any(r != "paper" for r, _, _ in pieces)
                else " (no COLREG-reward piece in this table)"
            )
            + "".join(f"; `{r}`: {note}" for r, note in SETTING_NOTES.items() if any(p == r for p, _, _ in pieces))
            + ".",
            "Held-out suites of 50 scenarios each (Imazu: the 22 cases once). IQM over seeds",
            "[95% stratified-bootstrap interval]. Near miss: an episode closer than the safe",
            "distance to some target. Compliance: the share of encounters in which own ship's",
            "manoeuvre was the one the rules ask for (`usv_jax.world.colreg.compliance`).",
            "`scripted colreg_pilot`: the rule-based pilot of `usv_jax.agents.colreg_pilot` on the",
            "same observation (deterministic: one run, so no interval); `scripted colreg_pilot_rule17`:",
            "the same pilot standing on before it gives way (`rule17_first`, its deadlines picked on the",
            "validation suites)"
            + (
                "; `scripted colreg_planner`: the planning pilot of `usv_jax.agents.colreg_planner`, which"
                " predicts a family of starboard turns and speed changes and judges them by the compliance"
                " checks (its settings picked on the validation suites by `colreg_planner_tune.py`), with"
                " own heading against each encounter's entry added to the observation."
                if (SCRIPTED, PLANNER) in PILOTS
                else "."
            ),
            "",
        ],
    )
    for suite in SUITES:
        lines += [f"## {suite}", ""]
        head = "| reward | algorithm | success | collision | near miss | compliance |"
        if suite == "imazu":
            head += " passed (of 22) | passed and compliant | per seed: passed / compliant |"
        lines += [head, "|" + "---|" * (head.count("|") - 1)]
        for reward, algo, dest in pieces:
            v = per_seed(dest, suite)
            cells = {m: stats.stratified_bootstrap(v[m], stats.iqm, reps=2000) for m in v}
            line = f"| {reward} | {algo} | " + " | ".join(_cell(v, cells, m, ".3f") for m in METRICS) + " |"
            if suite == "imazu":
                line += (
                    f" {_cell(v, cells, 'passed', '.1f')} | {_cell(v, cells, 'passed_and_compliant', '.1f')} | "
                    + ", ".join(f"{int(a)}/{int(b)}" for a, b in zip(v["passed"], v["passed_and_compliant"]))
                    + " |"
                )
            lines.append(line)
            rows.append(
                {
                    "reward": reward,
                    "algo": algo,
                    "suite": suite,
                    **{f"{m}_iqm_ci": [float(x) for x in cells[m]] for m in cells},
                    **{f"{m}_per_seed": [float(x) for x in v[m]] for m in v},
                }
            )
        lines.append("")
    best = max(
        (
            (r["reward"], r["algo"], s, ok, p)
            for r in rows
            if r["suite"] == "imazu" and r["reward"] != SCRIPTED
            for s, (ok, p) in enumerate(zip(r["passed_and_compliant_per_seed"], r["passed_per_seed"]))
        ),
        key=lambda t: (t[4] == 22, t[3], t[4]),
    )
    lines += imazu_cases(pieces)
    lines += [
        f"Most Imazu cases passed and compliant: {best[0]} reward, {best[1]}, seed {best[2]}: "
        f"{int(best[4])} of 22 passed, {int(best[3])} of them compliant (the tracks in `imazu_tracks.png`).",
        "",
    ]
    with open(os.path.join(args.results, "colreg.md"), "w") as f:
        f.write("\n".join(lines))
    write_json(
        os.path.join(args.results, "colreg.json"),
        {
            "scenario": SCENARIO,
            "seeds": args.seeds,
            "total_steps": int(args.total_steps),
            "colreg_reward": list(COLREG_REWARD),
            "rows": rows,
            "best_imazu": list(best),
        },
    )
    print("\n".join(lines))
    return best


def imazu_cases(pieces) -> list:
    """Markdown lines: per Imazu case, each piece's verdict per seed (``PC`` passed and
    compliant, ``P-`` passed only, ``-C`` compliant only, ``--`` neither) and the encounter
    types the first seed latched, so that the cases every policy loses stand out."""
    cols = []
    for reward, algo, dest in pieces:
        seeds = read_json(os.path.join(dest, "eval_imazu.json"))["per_seed"]
        cols.append((f"{reward} {algo}", seeds))
    lines = ["### Imazu, per case", "", "| case | types (first seed) | " + " | ".join(c for c, _ in cols) + " |"]
    lines.append("|" + "---|" * (len(cols) + 2))
    for k in range(len(cols[0][1][0]["per_episode"]) if cols else 0):
        cells = []
        for _, seeds in cols:
            eps = [s["per_episode"][k] for s in seeds]
            cells.append(" ".join(("P" if e["passed"] else "-") + ("C" if e["compliant"] else "-") for e in eps))
        types = ", ".join(cols[0][1][0]["per_episode"][k]["types"])
        lines.append(f"| {k + 1} | {types} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def plot_imazu(results: str, reward: str, algo: str, seed: int, path: str):
    """The 22 cases: own ship's track (the policy's), each target's straight course over the
    same time, start markers and the goal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from usv_jax.training import config as C

    env, params = C.EnvConfig(scenario="imazu").make_eval("imazu")
    dest = piece_dir(results, reward, algo)
    tracks = np.load(os.path.join(dest, "eval_imazu_tracks.npz"))["tracks"][seed]  # [steps, 22, 2]
    episodes = read_json(os.path.join(dest, "eval_imazu.json"))["per_seed"][seed]["per_episode"]
    fig, axes = plt.subplots(4, 6, figsize=(18, 12))
    for k, ax in zip(range(1, 23), axes.flat):
        _, state = env.reset_to(k - 1, params)
        ob = jax.tree.map(np.asarray, state.obstacles)
        tr = tracks[:, k - 1]
        n = int(np.sum(np.isfinite(tr[:, 0])))
        ax.plot(tr[:n, 0], tr[:n, 1], "C0-", lw=1.5)
        ax.plot(*np.asarray(env.pool_goal[k - 1]), "g*", ms=10)
        t = np.arange(n)[:, None] * float(params.dt)
        for j in np.nonzero(ob.poly_mask & ob.poly_moving)[0]:
            centre = ob.poly_vertices[j][ob.poly_vertex_mask[j]].mean(0)
            course = centre + t * ob.poly_cruise[j]
            ax.plot(course[:, 0], course[:, 1], "C3--", lw=1)
            ax.plot(*centre, "C3o", ms=4)
        e = episodes[k - 1]
        ax.set_title(
            f"case {k}: {'passed' if e['passed'] else 'failed'}, {'compliant' if e['compliant'] else 'not'}", fontsize=9
        )
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
    for ax in axes.flat[22:]:
        ax.axis("off")
    who = f"the scripted pilot {algo}" if reward == SCRIPTED else f"{algo} ({reward} reward, seed {seed})"
    fig.suptitle(f"Imazu cases: own ship (blue) under {who}; targets (red, dashed)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=SEEDS)
    ap.add_argument("--total-steps", type=float, default=protocol.TOTAL_STEPS)
    ap.add_argument("--algos", default=",".join(ALGOS))
    ap.add_argument(
        "--rewards",
        default=",".join(r for r in REWARDS if r not in VALIDATION_ONLY),
        help="of "
        + ", ".join(REWARDS)
        + " (those with a teacher: PPO, LSTM-PPO only; default: all but "
        + ", ".join(VALIDATION_ONLY)
        + ", probed on the validation suites only)",
    )
    ap.add_argument("--out", default="runs/colreg")
    ap.add_argument("--results", default=RESULTS, help="where finished pieces, the table and the figure go")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument(
        "--table-only",
        action="store_true",
        help="train nothing: write the table and the figure from the finished pieces",
    )
    args = ap.parse_args()
    for reward in args.rewards.split(","):
        for algo in args.algos.split(","):
            if reward in TEACHER_REWARDS and algo not in KICKSTART_ALGOS:
                continue  # A2C and SAC have no teacher
            dest = piece_dir(args.results, reward, algo)
            if not args.table_only and not os.path.exists(os.path.join(dest, "eval_imazu.json")):
                evaluate_piece(train_piece(args, reward, algo), dest, train_scenario(reward))
    # The table has every finished piece, whichever this call trained.
    dests = [(reward, algo, piece_dir(args.results, reward, algo)) for reward in REWARDS for algo in ALGOS]
    pieces = [piece for piece in dests if os.path.exists(os.path.join(piece[2], "eval_imazu.json"))]
    if not pieces:
        ap.error(f"no finished piece in {args.results}")
    for cell in PILOTS:
        pilot = piece_dir(args.results, *cell)
        if not os.path.exists(os.path.join(pilot, "eval_imazu.json")):
            evaluate_pilot(pilot, cell[1])
        pieces.append((*cell, pilot))
    reward, algo, seed, *_ = write_table(pieces, args)
    figures = [os.path.join(args.results, "imazu_tracks.png")]
    plot_imazu(args.results, reward, algo, seed, figures[0])
    for _, name in PILOTS:
        figures.append(os.path.join(args.results, f"imazu_tracks_{name.replace('colreg_', '')}.png"))
        plot_imazu(args.results, SCRIPTED, name, 0, figures[-1])
    print(json.dumps({"figures": figures}))


if __name__ == "__main__":
    main()
