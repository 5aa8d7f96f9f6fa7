#!/usr/bin/env python
"""A study piece's checkpoint chosen on the validation suites, per seed.

A piece's table row is its final policies.  A kickstarted student is closest to its
teacher early and drifts from the rules as the RL loss takes over, so the final iterate
need not be the most compliant one it passed through.  This script trains a piece again,
exactly as ``colreg_study.py`` does but with ``keep_policies=true`` (every evaluation's
policies saved; training itself is unchanged, so on the same machine the final policies
are the piece's own), then:

1. sails every kept policy on the validation suites (``colreg_converging_val`` and
   ``colreg_mixed_val``, 50 scenarios each, seeds 100-101: the suites every teacher and
   setting was chosen on), counting per seed the episodes passed and compliant;
2. picks per seed the kept policy with the most of them over both suites, the later of
   equals (the final policy stays unless an earlier one is strictly better): a rule fixed
   before any pick was sailed on a test suite;
3. sails the picks once on the test suites (``colreg_headon``, ``colreg_crossing``,
   ``colreg_overtaking``, ``colreg_mixed``, ``imazu``) and writes them beside the final
   policies' numbers.

The same run's final policies are sailed on the test suites too (``final/``), the row the
picks are measured against.  Restartable: the validation rows are appended to ``OUT/validation.csv`` and an update
found there is not sailed again.  Results: ``experiments/results/colreg/checkpoints/REWARD/``
(``validation.csv``, ``picks.json``).

    python experiments/colreg_checkpoints.py --out runs/colreg_checkpoints \\
        [--reward colreg_kickstart_held_converging_extremis_sow_pool512_4m_late_clear]

``picks.json`` also says how the retrained run differs from the table's piece (config
fields, and per seed the first chunk whose training metrics differ).

Result (2026-12-25, 2-core AMD EPYC, CPU family 26; experiments/COLREG_STUDY.md has the
rest): the clear pilot's LSTM-PPO piece, 31 evaluations a seed; picks at 53, 54, 51, 56 and
54 of 100 on the validation suites (final policies 48, 52, 51, 46, 47); on ``imazu`` the
picks pass 18.7 cases and 14.7 compliantly (IQM; per seed 18/13, 19/15, 19/16, 22/19,
17/11), the same run's final policies 18.3 and 15.0 (17/14, 19/15, 19/16, 20/16, 17/13),
and the table's piece (trained on another CPU, same config and teacher) 21.7 and 17.7.
Three new seeds (``--seed 1 --seeds 3``): picks 15/12, 22/16, 19/15, final policies 21/16,
18/13, 20/15; over the eight seeds the picks average 14.6 compliant cases, the final
policies 14.75.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import sys
import types

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(__file__))
import colreg_study  # noqa: E402

from usv_jax import evaluation  # noqa: E402
from usv_jax.training import runs  # noqa: E402
from usv_jax.training.runs import read_json, write_json  # noqa: E402

REWARD = "colreg_kickstart_held_converging_extremis_sow_pool512_4m_late_clear"
ALGO = "lstm_ppo"
VALIDATION = ("colreg_converging_val", "colreg_mixed_val")
EPISODES = 50
RESULTS = os.path.join(colreg_study.RESULTS, "checkpoints")


def piece_run(out: str, reward: str, algo: str) -> str:
    """The run directory of ``reward``'s ``algo`` piece under ``out``, as train_piece lays it out."""
    return colreg_study.run_dir(os.path.join(out, reward, algo), colreg_study.train_scenario(reward), algo)


def train(out: str, reward: str, algo: str, quiet: bool, seed: int = 0, seeds: int = colreg_study.SEEDS) -> str:
    """The piece, with every evaluation's policies kept (a finished one is not retrained);
    ``seed``: the base seed (0: the study's seeds; another gives ``seeds`` new ones)."""
    args = types.SimpleNamespace(out=out, seeds=seeds, total_steps=colreg_study.protocol.TOTAL_STEPS, quiet=quiet)
    src = piece_run(out, reward, algo)
    if os.path.exists(os.path.join(src, "summary.json")):
        return src
    return colreg_study.train_piece(args, reward, algo, extra=("keep_policies=true", f"seed={seed}"))


def validation_rows(kept, path: str) -> list:
    """Every kept policy's passed-and-compliant count per seed on each validation suite
    (``kept``: what :func:`usv_jax.evaluation.kept_policies` returns), appended to ``path``
    (CSV) as each update's are sailed; updates already there are kept."""
    done = []
    if os.path.exists(path):
        with open(path) as f:
            done = list(csv.DictReader(f))
    seen = {int(r["update"]) for r in done}
    cfg, algo, updates, load = kept
    evaluators = {}
    fields = ("update", "seed", "suite", "passed", "passed_and_compliant", "success_rate", "compliance_rate")
    for u in (u for u in updates if u not in seen):
        params, rows = load(u), []
        for suite in VALIDATION:
            if suite not in evaluators:
                env, env_params = cfg.env.make_eval(suite)
                evaluators[suite] = evaluation.make_evaluator(algo, env, env_params, EPISODES)
            for seed, summary in enumerate(map(evaluation.summarise, evaluators[suite](params))):
                rows.append(
                    {
                        "update": u,
                        "seed": seed,
                        "suite": suite,
                        "passed": sum(e["passed"] for e in summary["per_episode"]),
                        "passed_and_compliant": summary["passed_and_compliant"],
                        "success_rate": summary["success_rate"],
                        "compliance_rate": round(summary["compliance_rate"], 4),
                    }
                )
        runs.append_rows(path, fields, [[r[k] for k in fields] for r in rows])
        done += rows
        score = [sum(r["passed_and_compliant"] for r in rows if r["seed"] == s) for s in range(cfg.seeds)]
        print(f"update {u}: passed and compliant over {'+'.join(VALIDATION)} per seed {score}", flush=True)
    # The CSV's rows come back as text: counts as int, rates as float, as sailed.
    kinds = {"suite": str, "success_rate": float, "compliance_rate": float}
    return [{k: kinds.get(k, int)(v) for k, v in r.items()} for r in done]


def picks(rows: list) -> dict:
    """Per seed, the update whose policy passed most validation episodes compliantly over
    both suites, the later of equals, with its score and the final policy's."""
    out = {}
    for seed in sorted({r["seed"] for r in rows}):
        score = {}
        for r in rows:
            if r["seed"] == seed:
                score[r["update"]] = score.get(r["update"], 0) + r["passed_and_compliant"]
        best = max(score, key=lambda u: (score[u], u))
        last = max(score)
        out[seed] = {"update": best, "validation": score[best], "final_update": last, "final_validation": score[last]}
    return out


def sail_picks(kept, chosen: dict, dest: str, evaluators: dict) -> dict:
    """The picked policies (one update per seed) on every test suite, files into ``dest``
    as a study piece's; returns per seed the Imazu cases passed and passed compliantly.
    ``evaluators`` (suite -> (env, evaluator)) is filled on the first call and reused, so
    the picks and the final policies share one compiled program per suite."""
    cfg, algo, _, load = kept
    by_update = {u: load(u) for u in sorted({c["update"] for c in chosen.values()})}
    params = jax.tree.map(
        lambda *x: jnp.stack(x),
        *[jax.tree.map(lambda a, s=s: a[s], by_update[chosen[s]["update"]]) for s in sorted(chosen)],
    )
    os.makedirs(dest, exist_ok=True)
    for suite in colreg_study.SUITES:
        if suite not in evaluators:
            env, env_params = cfg.env.make_eval(suite)
            imazu = suite == "imazu"
            evaluators[suite] = env, evaluation.make_evaluator(algo, env, env_params, 22 if imazu else EPISODES, imazu)
        env, evaluate = evaluators[suite]
        per_seed = evaluate(params)
        result = evaluation.report(per_seed, env, suite, dest, suffix=f"_{suite}")
        print(f"{suite}: success {result['success_rate']:.3f}, compliance {result['compliance_rate']:.3f}", flush=True)
    seeds = colreg_study.per_seed(dest, "imazu")
    return {
        "passed": seeds["passed"].astype(int).tolist(),
        "passed_and_compliant": seeds["passed_and_compliant"].astype(int).tolist(),
    }


def against_table(src: str, piece: str) -> dict:
    """How the retrained run ``src`` differs from the table's piece ``piece``: the config
    fields that differ, and per seed the first chunk whose training metrics differ (None:
    the same to the last digit throughout, as on the machine that trained it)."""

    def flat(d, prefix=""):
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    mine, theirs = (flat(read_json(os.path.join(d, "config.json"))) for d in (src, piece))
    fields = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
    rows = []
    for d in (src, piece):
        with open(os.path.join(d, "metrics.csv")) as f:
            rows.append(list(csv.DictReader(f)))
    first = {}
    for a, b in zip(*rows):
        same = all(a[k] == b[k] for k in a if k != "wall_s")
        if not same and a["seed"] not in first:
            first[a["seed"]] = int(a["chunk"])
    seeds = sorted({int(r["seed"]) for r in rows[0]})
    return {"config_fields_differing": fields, "first_differing_chunk": [first.get(str(s)) for s in seeds]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/colreg_checkpoints")
    ap.add_argument("--reward", default=REWARD, choices=sorted(colreg_study.REWARDS))
    ap.add_argument("--algo", default=ALGO, choices=colreg_study.KICKSTART_ALGOS)
    ap.add_argument("--seed", type=int, default=0, help="base seed (0: the study piece's seeds, retrained)")
    ap.add_argument("--seeds", type=int, default=colreg_study.SEEDS)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    src = train(args.out, args.reward, args.algo, args.quiet, args.seed, args.seeds)
    retrain = args.seed == 0 and args.seeds == colreg_study.SEEDS  # the table's piece again
    results = os.path.join(RESULTS, args.reward, args.algo, *(() if retrain else (f"seed_{args.seed}",)))
    os.makedirs(results, exist_ok=True)
    kept, evaluators = evaluation.kept_policies(src), {}
    rows = validation_rows(kept, os.path.join(results, "validation.csv"))
    chosen = picks(rows)
    print(json.dumps({"picks": chosen}), flush=True)
    imazu = sail_picks(kept, chosen, results, evaluators)
    # The same run's final policies, the row the pick is measured against (a retrained
    # piece need not be the table's bit for bit: another CPU rounds differently).
    last = {s: {"update": c["final_update"]} for s, c in chosen.items()}
    imazu_last = sail_picks(kept, last, os.path.join(results, "final"), evaluators)
    for f in colreg_study.KEPT:  # the retrained run's config, summary and curves
        shutil.copy2(os.path.join(src, f), os.path.join(results, "final", f))
    out = {
        "piece": args.reward,
        "algo": args.algo,
        "validation_suites": list(VALIDATION),
        "rule": "per seed the most validation episodes passed and compliant over both suites, the later of equals",
        "picks": {str(s): c for s, c in chosen.items()},
        "imazu_picked": imazu,
        "imazu_final": imazu_last,
        "base_seed": args.seed,
    }
    if retrain:
        piece = colreg_study.piece_dir(colreg_study.RESULTS, args.reward, args.algo)
        table = colreg_study.per_seed(piece, "imazu")
        out["imazu_table_piece"] = {k: table[k].astype(int).tolist() for k in ("passed", "passed_and_compliant")}
        out["retrain_against_table_piece"] = against_table(src, piece)
    write_json(os.path.join(results, "picks.json"), out)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
