#!/usr/bin/env python
"""The comparison study: ``usv-jax sweep`` with the study's settings
(``experiments/protocol.py``), 4 algorithms x 2 scenarios x 10 seeds, run one
(scenario, algorithm) piece at a time.

Restartable, also on another machine: a piece in progress resumes from its checkpoint in
``--out``; a finished piece has the files the report needs (config, summary, evaluation,
curves, metrics, tracks) copied into ``--keep`` (in the repo), and a piece found there is
not trained again.  After the last piece the report (table, figures) is written into
``--keep``, from which ``usv-jax report DIR`` redraws it.

    python experiments/table1.py --out runs/table1 [--scenarios paper_simple] [--algos sac]
"""

import argparse
import os
import shutil
import sys

sys.path.insert(0, os.path.dirname(__file__))
import protocol  # noqa: E402

from usv_jax.sweep import SWEEP_FILE, run_dir, sweep  # noqa: E402
from usv_jax.training.runs import read_json, write_json  # noqa: E402

KEEP = os.path.join(os.path.dirname(__file__), "results", "study")
KEPT = ("config.json", "summary.json", "eval.json", "eval_curve.csv", "metrics.csv", "eval_tracks.npz")


def keep(out: str, dest: str, scenario: str, algo: str):
    src, dst = run_dir(out, scenario, algo), run_dir(dest, scenario, algo)
    os.makedirs(dst, exist_ok=True)
    for f in KEPT:
        shutil.copy2(os.path.join(src, f), os.path.join(dst, f))
    if algo == "lstm_ppo" and scenario == "paper_simple":  # Fig. 15: tracks after increasing training
        shutil.copytree(os.path.join(src, "eval_history"), os.path.join(dst, "eval_history"), dirs_exist_ok=True)
    # The union of the pieces kept so far, with the study's settings.
    spec = read_json(os.path.join(out, SWEEP_FILE))
    path = os.path.join(dest, SWEEP_FILE)
    if os.path.exists(path):
        old = read_json(path)
        spec["algos"] = list(dict.fromkeys([*old["algos"], *spec["algos"]]))
        spec["scenarios"] = list(dict.fromkeys([*old["scenarios"], *spec["scenarios"]]))
    write_json(path, spec)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/table1", help="run directories (checkpoints; not in the repo)")
    ap.add_argument("--keep", default=KEEP, help="where finished pieces are kept (in the repo)")
    ap.add_argument("--scenarios", default="paper_simple,paper_complex", help="comma-separated")
    ap.add_argument("--algos", default="lstm_ppo,ppo,a2c,sac", help="comma-separated")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    scenarios = [s for s in args.scenarios.split(",") if s]
    algos = [a for a in args.algos.split(",") if a]
    cfg = protocol.sweep_config(algos=tuple(algos), scenarios=tuple(scenarios))  # validates everything first
    for scenario in scenarios:
        for algo in algos:
            if os.path.exists(os.path.join(run_dir(args.keep, scenario, algo), "summary.json")):
                print(f"[table1] {scenario}/{algo}: kept earlier, skipped", flush=True)
                continue
            # Every piece carries the whole study's overrides, so sweep.json agrees across pieces.
            piece = protocol.sweep_config(algos=(algo,), scenarios=(scenario,), overrides=cfg.overrides)
            sweep(piece, args.out, verbose=not args.quiet, report=False)
            keep(args.out, args.keep, scenario, algo)
    from usv_jax.analysis import report

    spec = read_json(os.path.join(args.keep, SWEEP_FILE))
    done = all(
        os.path.exists(os.path.join(run_dir(args.keep, s, a), "summary.json"))
        for s in spec["scenarios"]
        for a in spec["algos"]
    )
    report.write(args.keep, verbose=not args.quiet)
    print(f"[table1] report in {args.keep}" + ("" if done else " (some pieces are still missing)"))
    return cfg


if __name__ == "__main__":
    try:
        main()
    except ValueError as e:
        print(f"table1.py: error: {e}", file=sys.stderr)
        sys.exit(2)
