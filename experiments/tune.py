#!/usr/bin/env python
"""Tuning behind the comparison study, on validation scenarios only.

Every algorithm gets the same budget: 5 configurations (its preset and 4 changes of the
settings that matter for it) x 2 seeds x 1M environment steps on ``paper_complex``, with
the study's other settings (``protocol.COMMON``).  Each run is evaluated on the 50
validation scenarios ``paper_complex_val`` (seeds 900,000-900,049, apart from every
training pool and from the reported test suite ``paper_complex``).  The pick per
algorithm: the highest mean final validation success over the 2 seeds, ties broken by
the mean validation success over the second half of the run (the faster learner).  The
picks go to ``experiments/results/tuning.json``, which ``protocol.py`` reads, and the
whole search to ``experiments/results/tuning.md``.

Restartable, also on another machine: every configuration is a ``usv-jax sweep`` run
directory, resumed from its checkpoint if unfinished; a finished one has its small files
(config, summary, evaluation curve) copied to ``experiments/results/tuning/<algo>/<name>/``
in the repo, and a configuration found there is not trained again.

    python experiments/tune.py --out runs/tune            # train what is missing, then write
    python experiments/tune.py --out runs/tune --algos sac  # one algorithm's grid
    python experiments/tune.py --out runs/tune --write-only # tables from finished runs
"""

import argparse
import csv
import json
import os
import shutil
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import protocol  # noqa: E402

from usv_jax.sweep import SweepConfig, run_dir, sweep  # noqa: E402

SCENARIO = "paper_complex"
SUITE = "paper_complex_val"
SEEDS = 2
TOTAL_STEPS = 1_000_000

# name -> overrides; the first of each is the preset.  What each grid varies is what the
# literature tunes for that method: SAC replay ratio, tau, temperature and lr; A2C updates
# per budget (boats per update) and lr; PPO lr and epochs; LSTM-PPO lr, epochs and
# sequence (rollout) length.  The on-policy grids also try 256 boats per seed (4x the
# updates in the budget): the PPO preset's 1024 boats make only 30 updates in 1M steps,
# and its validation success after them (0.43 mean) was the first result of this search.
GRIDS = {
    "lstm_ppo": {
        "preset": [],
        "lr=1e-3": ["agent.lr=0.001"],
        "epochs=4": ["agent.epochs=4"],
        "seq=64": ["agent.rollout_len=64"],
        "boats=256": ["agent.num_boats=256"],
    },
    "ppo": {
        "preset": [],
        "lr=1e-3": ["agent.lr=0.001"],
        "epochs=4": ["agent.epochs=4"],
        "lr=1e-3,epochs=4": ["agent.lr=0.001", "agent.epochs=4"],
        "boats=256": ["agent.num_boats=256"],
    },
    "a2c": {
        "preset": [],
        "lr=3e-4": ["agent.lr=0.0003"],
        "lr=1.5e-3": ["agent.lr=0.0015"],
        "boats=16": ["agent.num_boats=16"],
        "boats=64": ["agent.num_boats=64"],
    },
    "sac": {
        "preset": [],
        "lr=1e-3": ["agent.lr=0.001"],
        "tau=0.05": ["agent.tau=0.05"],
        "replay=16": ["agent.grad_steps=2"],
        "alpha0=0.02": ["agent.init_alpha=0.02"],
    },
}
RESULTS = os.path.join(os.path.dirname(__file__), "results")
KEPT = ("config.json", "summary.json", "eval_curve.csv")  # what the tables need, per configuration


def config_dir(out: str, algo: str, name: str) -> str:
    safe = name.replace("=", "_").replace(",", "+")
    return os.path.join(out, algo, safe)


def kept_dir(algo: str, name: str) -> str:
    """Where the repo keeps a finished configuration's small files."""
    return config_dir(os.path.join(RESULTS, "tuning"), algo, name)


def keep(out: str, algo: str, name: str):
    src = run_dir(config_dir(out, algo, name), SCENARIO, algo)
    dst = kept_dir(algo, name)
    os.makedirs(dst, exist_ok=True)
    for f in KEPT:
        shutil.copy2(os.path.join(src, f), os.path.join(dst, f))


# The presets this search started from: PPO and LSTM-PPO had 1024 boats per seed then.
# The search picked 256, which has since become their presets' default; the grid keeps
# its starting point so that it reruns the configurations it ran.
SEARCHED_FROM = {"ppo": ("agent.num_boats=1024",), "lstm_ppo": ("agent.num_boats=1024",)}


def sweep_config(algo: str, overrides) -> SweepConfig:
    own = (*protocol.common_overrides(algo), *SEARCHED_FROM.get(algo, ()), *overrides)
    return SweepConfig(
        algos=(algo,),
        scenarios=(SCENARIO,),
        seeds=SEEDS,
        total_steps=TOTAL_STEPS,
        overrides=(f"eval_suite={SUITE}", *own),
        eval_every=protocol.EVAL_EVERY,
        log_every=protocol.log_every(algo, own),
    )


def read_curve(d: str):
    """{seed: [(env_steps, success), ...]} from a run's eval_curve.csv."""
    out = {}
    with open(os.path.join(d, "eval_curve.csv")) as f:
        for row in csv.DictReader(f):
            out.setdefault(int(row["seed"]), []).append((int(row["env_steps"]), float(row["success_rate"])))
    return out


def score(d: str):
    """(mean final validation success, mean over the second half, per-seed finals) of a run."""
    curve = read_curve(d)
    finals = [pts[-1][1] for _, pts in sorted(curve.items())]
    late = [np.mean([s for n, s in pts if n > TOTAL_STEPS / 2]) for _, pts in sorted(curve.items())]
    return float(np.mean(finals)), float(np.mean(late)), finals


def write(out: str, algos):
    picks, lines = {}, []
    lines += [
        "# Tuning on validation scenarios",
        "",
        "Written by `python experiments/tune.py` (its docstring has the protocol): per algorithm",
        f"5 configurations x {SEEDS} seeds x {TOTAL_STEPS:,} env steps on `{SCENARIO}`, scored on the",
        f"validation suite `{SUITE}` (50 scenarios, seeds 900,000-900,049), never on the test",
        "suites that the study reports. Pick: highest mean final validation success, then the",
        "highest mean validation success over the run's second half.",
        "",
        "| algorithm | configuration | final val. success (mean) | per seed | 2nd-half mean | pick |",
        "|---|---|---|---|---|---|",
    ]
    for algo in algos:
        rows = []  # in grid order; None where the configuration has not finished
        for name, overrides in GRIDS[algo].items():
            d = kept_dir(algo, name)
            rows.append((*score(d), name, overrides) if os.path.exists(os.path.join(d, "summary.json")) else None)
        done = [r for r in rows if r is not None]
        # A pick only from a complete grid: every algorithm gets the same budget.
        best = max(done, key=lambda r: (r[0], r[1])) if len(done) == len(rows) else None
        if best is not None:
            picks[algo] = {"name": best[3], "overrides": best[4], "val_success": best[0]}
        for name, row in zip(GRIDS[algo], rows):
            if row is None:
                lines.append(f"| {algo} | {name} | (not run yet) | | | |")
                continue
            final, late, finals = row[:3]
            per_seed = ", ".join(f"{x:.2f}" for x in finals)
            mark = "**pick**" if best is not None and name == best[3] else ""
            lines.append(f"| {algo} | {name} | {final:.3f} | {per_seed} | {late:.3f} | {mark} |")
    with open(os.path.join(RESULTS, "tuning.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(RESULTS, "tuning.json"), "w") as f:
        json.dump(
            {"scenario": SCENARIO, "suite": SUITE, "seeds": SEEDS, "total_steps": TOTAL_STEPS, "picks": picks},
            f,
            indent=1,
        )
    print("\n".join(lines))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/tune")
    ap.add_argument("--algos", default=",".join(GRIDS))
    ap.add_argument("--write-only", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    algos = [a for a in args.algos.split(",") if a]
    for a in algos:
        if a not in GRIDS:
            print(f"tune.py: error: --algos contains {a!r}: choose from {list(GRIDS)}", file=sys.stderr)
            sys.exit(2)
    if not args.write_only:
        for algo in algos:
            for name, overrides in GRIDS[algo].items():
                if os.path.exists(os.path.join(kept_dir(algo, name), "summary.json")):
                    continue  # finished, here or on another machine
                print(f"[tune] {algo} {name}", flush=True)
                out = config_dir(args.out, algo, name)
                sweep(sweep_config(algo, overrides), out, verbose=not args.quiet, report=False)
                keep(args.out, algo, name)
    write(args.out, algos)
