"""The comparison report of a sweep directory (``usv-jax sweep``): Table 1 with intervals,
the raw per-seed values and the figures.

Per run (``OUT/<scenario>/<algo>/``) the per-seed values come from the final held-out
evaluation (``eval.json``: deterministic policy, curiosity off, the scenario's held-out
suite) and from ``summary.json`` (convergence).  Aggregates are the IQM and the mean over
seeds with 95% stratified-bootstrap intervals (:mod:`usv_jax.analysis.stats`); "all" pools
the scenarios as strata.  ``P(LSTM-PPO > X)`` is the probability that a LSTM-PPO seed has
a higher held-out success rate than a seed of X on the same scenario.

Convergence: the first held-out evaluation from which a seed's success rate stays at or
above 90% at every later evaluation of the run, in environment steps per seed and in
wall seconds since the start of the run (compilation included; all K seeds of an
algorithm train together in one program, so this is the wall time of K seeds).  A seed
that never gets there has no value; the count that did is reported beside the aggregate.

Success at an equal wall-clock budget (the paper's convergence-time axis): per scenario,
W is the shortest total training time of the algorithms in it, and each seed's value is
its held-out success at the last evaluation at or before W seconds (``eval_curve.csv``);
the same at W/4, where the algorithms' speeds of learning differ most.

Cost per algorithm (``budget`` in ``table1.json``): boats per seed, gradient steps per
seed, the replay ratio (times each collected transition is learned from) and the FLOPs
per environment step of one update (:func:`usv_jax.analysis.flops.jaxpr_flops`, every
loop iteration counted; the whole update: env steps, network passes, optimiser).

Plateau check: the IQM over seeds of held-out success at each evaluation point, and its
range over the last fifth of the budget; a range of at most 0.05 (2.5 episodes of 50)
reads as flat.

The paper's Table 1 (convergence time and path length measured on its route, Fig. 10;
success rate in its complex environment, Fig. 11) is printed beside ours.
"""

from __future__ import annotations

import csv
import json
import os
import time

import jax
import numpy as np

from usv_jax.agents import registry
from usv_jax.analysis import stats
from usv_jax.training.runs import read_json

ALGO_NAMES = {name: spec.title for name, spec in registry.ALGOS.items()}
PAPER = {  # Table 1 of the paper
    "lstm_ppo": {"convergence_h": 1.5, "path_length_m": 198.52, "success_rate": 0.867},
    "ppo": {"convergence_h": 1.9, "path_length_m": 224.72, "success_rate": 0.674},
    "sac": {"convergence_h": 1.8, "path_length_m": 210.37, "success_rate": 0.638},
    "a2c": {"convergence_h": 2.5, "path_length_m": 256.34, "success_rate": 0.538},
}
# (key, label, format); the first five come from eval.json per_seed, the last two from summary.json.
METRICS = (
    ("success_rate", "success", "{:.3f}"),
    ("collision_rate", "collision", "{:.3f}"),
    ("path_length_mean", "path [m]", "{:.1f}"),
    ("path_length_ratio_mean", "path / straight", "{:.3f}"),
    ("time_to_goal_mean", "time to goal [s]", "{:.1f}"),
    ("smoothness", "yaw rate [deg/s]", "{:.2f}"),
    ("convergence_env_steps", "steps to 90% held", "{:,.0f}"),
    ("convergence_wall_s", "wall s to 90% held", "{:,.0f}"),
    ("success_at_quarter_wall", "success at W/4", "{:.3f}"),
    ("success_at_equal_wall", "success at W", "{:.3f}"),
)
PLATEAU_FRACTION = 0.2  # the last fifth of the budget
PLATEAU_RANGE = 0.05  # IQM success may move this much there and still read as flat


def load_sweep(out_dir: str) -> tuple[dict, dict]:
    """(sweep spec, {(scenario, algo): run dict}) for every finished run of the sweep."""
    spec = read_json(os.path.join(out_dir, "sweep.json"))
    runs = {}
    for scenario in spec["scenarios"]:
        for algo in spec["algos"]:
            d = os.path.join(out_dir, scenario, algo)
            if not (os.path.exists(os.path.join(d, "summary.json")) and os.path.exists(os.path.join(d, "eval.json"))):
                continue
            evaluation = read_json(os.path.join(d, "eval.json"))
            runs[(scenario, algo)] = {
                "dir": d,
                "summary": read_json(os.path.join(d, "summary.json")),
                "eval": evaluation,
                "curve": eval_curve(d, len(evaluation["per_seed"])),
            }
    return spec, runs


def eval_curve(run_dir: str, seeds: int) -> dict:
    """The held-out evaluations of the run in ``run_dir`` (``eval_curve.csv``): env_steps
    [E], wall_s [E], success [E, seeds]."""
    from usv_jax.analysis.run_plots import _by_seed, read_csv

    cols = read_csv(os.path.join(run_dir, "eval_curve.csv"))
    if not cols:
        return {"env_steps": np.zeros(0), "wall_s": np.zeros(0), "success": np.zeros((0, seeds))}
    steps, success = _by_seed(cols, "env_steps", "success_rate")
    _, wall = _by_seed(cols, "env_steps", "wall_s")  # the same for every seed: they train together
    return {"env_steps": steps, "wall_s": np.nanmax(wall, axis=0), "success": success.T}


def success_at(curve: dict, wall_s: float) -> np.ndarray:
    """Per seed: held-out success at the last evaluation at or before ``wall_s`` (0 before the first)."""
    done = np.nonzero(curve["wall_s"] <= wall_s + 1e-9)[0]
    if len(done) == 0:
        return np.zeros(curve["success"].shape[1])
    return curve["success"][done[-1]]


def plateau(curve: dict, total_steps: int) -> dict:
    """IQM over seeds at each evaluation, and its range over the last fifth of the budget."""
    iqm = np.array([stats.iqm(row) for row in curve["success"]]) if len(curve["env_steps"]) else np.zeros(0)
    last = curve["env_steps"] >= (1.0 - PLATEAU_FRACTION) * total_steps
    spread = float(np.ptp(iqm[last])) if last.any() else float("nan")
    return {
        "env_steps": curve["env_steps"].tolist(),
        "iqm_success": iqm.tolist(),
        "last_fifth_range": spread,
        "flat": bool(np.isfinite(spread) and spread <= PLATEAU_RANGE),
    }


def run_budget(run: dict) -> dict:
    """Boats, gradient steps, replay ratio and FLOPs per env step of a run's algorithm."""
    from usv_jax.analysis.flops import flop_bounds
    from usv_jax.training import runs as runs_lib

    cfg = runs_lib.read_config(run["dir"])
    agent = cfg.agent
    _, _, algo = runs_lib.build(cfg)
    state = jax.eval_shape(algo.init, jax.random.key(0))
    f, hi = flop_bounds(lambda s: algo.update(s)[0], state)
    return {
        "boats_per_seed": agent.num_boats,
        "gradient_steps_per_seed": agent.num_updates * agent.gradient_steps_per_update,
        "replay_ratio": float(agent.replay_ratio),
        "flops_per_env_step": f["total"] / algo.steps_per_update,  # every cond's cheapest branch
        "flops_per_env_step_upper": hi["total"] / algo.steps_per_update,  # and its costliest
        "matmul_flops_per_env_step": f["matmul"] / algo.steps_per_update,
    }


def per_seed_values(run: dict, equal_wall_s: float | None = None) -> dict:
    """metric -> float array over seeds (NaN where undefined)."""
    out = {k: np.array([s[k] for s in run["eval"]["per_seed"]], float) for k, _, _ in METRICS[:6]}
    conv = run["summary"].get("convergence_90", {})
    seeds = len(run["eval"]["per_seed"])
    for key, field in (("convergence_env_steps", "env_steps"), ("convergence_wall_s", "wall_s")):
        out[key] = np.array([conv[str(i)][field] if conv.get(str(i)) else np.nan for i in range(seeds)], float)
    wall = run["summary"]["wall_s"] if equal_wall_s is None else equal_wall_s
    curve = run["curve"]
    out["success_at_quarter_wall"] = success_at(curve, wall / 4)
    out["success_at_equal_wall"] = success_at(curve, wall)
    return out


def _interval(values_by_task, statistic, reps, seed):
    point, lo, hi = stats.stratified_bootstrap(values_by_task, statistic, reps=reps, seed=seed)
    return {"point": point, "low": lo, "high": hi}


def build_table(out_dir: str, reps: int = 2000, seed: int = 0) -> dict:
    """Everything ``table1.json`` holds (see the module docstring)."""
    spec, runs = load_sweep(out_dir)
    if not runs:
        raise ValueError(f"{out_dir!r} holds no finished runs (summary.json and eval.json): run the sweep first")
    algos = [a for a in spec["algos"] if any((s, a) in runs for s in spec["scenarios"])]
    scenarios = [s for s in spec["scenarios"] if any((s, a) in runs for a in algos)]
    # Equal wall-clock budget per scenario: the shortest run's total training time.
    equal_wall = {sc: min(runs[(sc, a)]["summary"]["wall_s"] for a in algos if (sc, a) in runs) for sc in scenarios}
    values = {k: per_seed_values(r, equal_wall[k[0]]) for k, r in runs.items()}
    budgets = {f"{sc}/{a}": run_budget(r) for (sc, a), r in runs.items()}
    plateaus = {
        f"{sc}/{a}": plateau(r["curve"], int(r["summary"]["env_steps_per_seed"])) for (sc, a), r in runs.items()
    }
    rows = []
    for group in [*scenarios, "all"]:
        tasks = scenarios if group == "all" else [group]
        for algo in algos:
            if not all((s, algo) in runs for s in tasks):
                continue
            row = {"scenario": group, "algo": algo, "seeds": [len(values[(s, algo)]["success_rate"]) for s in tasks]}
            for key, _, _ in METRICS:
                by_task = [values[(s, algo)][key] for s in tasks]
                row[key] = {
                    "iqm": _interval(by_task, stats.iqm, reps, seed),
                    "mean": _interval(by_task, stats.mean, reps, seed),
                    "n_finite": int(sum(np.isfinite(v).sum() for v in by_task)),
                    "per_seed": {
                        s: [None if not np.isfinite(x) else float(x) for x in values[(s, algo)][key]] for s in tasks
                    },
                }
            if algo != "lstm_ppo" and all((s, "lstm_ppo") in runs for s in tasks):
                p, lo, hi = stats.probability_of_improvement(
                    [values[(s, "lstm_ppo")]["success_rate"] for s in tasks],
                    [values[(s, algo)]["success_rate"] for s in tasks],
                    reps=reps,
                    seed=seed,
                )
                row["p_lstm_ppo_better_success"] = {"point": p, "low": lo, "high": hi}
            row["wall_s"] = float(sum(runs[(s, algo)]["summary"]["wall_s"] for s in tasks))
            row["env_steps_per_seed"] = int(runs[(tasks[0], algo)]["summary"]["env_steps_per_seed"])
            rows.append(row)
    first = next(iter(runs.values()))["summary"]
    return {
        "spec": spec,
        "rows": rows,
        "paper": PAPER,
        "equal_wall_s": equal_wall,
        "budget": budgets,
        "plateau": plateaus,
        "machine": first.get("machine"),
        "total_wall_s": float(sum(r["summary"]["wall_s"] for r in runs.values())),
        "eval_episodes_per_seed": first.get("eval_episodes", spec.get("eval_episodes")),
        "bootstrap_reps": reps,
        "written": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def _fmt_interval(cell: dict, fmt: str, agg: str = "iqm") -> str:
    c = cell[agg]
    if not np.isfinite(c["point"]):
        return "n/a"
    s = fmt.format(c["point"])
    if np.isfinite(c["low"]):
        s += f" [{fmt.format(c['low'])}, {fmt.format(c['high'])}]"
    return s


def _markdown(table: dict) -> str:
    spec, m = table["spec"], table["machine"] or {}
    boats = f"{spec['num_boats']} boats" if spec["num_boats"] else "boats per seed: each algorithm its own, below"
    lines = [
        "# Table 1: LSTM-PPO vs PPO, SAC and A2C",
        "",
        f"{spec['seeds']} seeds per algorithm and scenario, {spec['total_steps']:,} environment steps per seed "
        f"({boats}); "
        "final policy evaluated deterministically on "
        f"{spec['eval_episodes']} held-out scenarios per seed (yaw rate: mean absolute, a smoothness measure). "
        "Cells: IQM over seeds [95% stratified-bootstrap interval]. "
        f"Machine: {m.get('cpu', '?')} ({m.get('cpu_count', '?')} cores), JAX {m.get('jax', '?')} "
        f"on {m.get('backend', '?')}. Total training wall time {table['total_wall_s'] / 60:.1f} min. "
        "Success at W (and W/4): at the last evaluation within the equal wall-clock budget W = "
        + ", ".join(f"{w:,.0f} s ({sc})" for sc, w in table["equal_wall_s"].items())
        + ", the shortest run's training time in each scenario (all seeds of a run train together, so wall "
        "seconds are those of the whole run).",
        "",
    ]
    head = ["scenario", "algorithm", *[label for _, label, _ in METRICS], "P(LSTM-PPO > X), success"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in table["rows"]:
        cells = [row["scenario"], ALGO_NAMES[row["algo"]]]
        for key, _, fmt in METRICS:
            c = _fmt_interval(row[key], fmt)
            n, total = row[key]["n_finite"], sum(row["seeds"])
            if key.startswith("convergence"):
                c += f" ({n}/{total} reached)"
            elif n < total and n > 0:  # a metric of successful episodes only: seeds with none are left out
                c += f" ({n}/{total} seeds)"
            cells.append(c)
        p = row.get("p_lstm_ppo_better_success")
        cells.append(f"{p['point']:.2f} [{p['low']:.2f}, {p['high']:.2f}]" if p and np.isfinite(p["point"]) else "-")
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Cost per algorithm and scenario: boats per seed, gradient steps per seed, replay ratio (times each "
        "collected transition is learned from), FLOPs per env step of one whole update (env, networks, optimiser; "
        "every loop iteration counted; each conditional at its cheapest-costliest branch: the time-out bootstrap "
        "of the on-policy rollouts runs only in some steps, SAC's learning step in nearly all), "
        "and the plateau check: the range of the IQM held-out success over the "
        f"last {PLATEAU_FRACTION:.0%} of the budget (flat: at most {PLATEAU_RANGE}).",
        "",
        "| scenario | algorithm | boats/seed | gradient steps/seed | replay ratio | MFLOP/env step | "
        "IQM success range, last fifth | flat |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, b in table["budget"].items():
        sc, algo = key.split("/")
        pl = table["plateau"][key]
        lines.append(
            f"| {sc} | {ALGO_NAMES[algo]} | {b['boats_per_seed']} | {b['gradient_steps_per_seed']:,} | "
            f"{b['replay_ratio']:g} | {b['flops_per_env_step'] / 1e6:.2f}-{b['flops_per_env_step_upper'] / 1e6:.2f} | "
            f"{pl['last_fifth_range']:.3f} | "
            f"{'yes' if pl['flat'] else 'no'} |"
        )
    lines += [
        "",
        "Means instead of IQMs (same intervals' method):",
        "",
        "| scenario | algorithm | success | collision | path [m] |",
        "|---|---|---|---|---|",
    ]
    for row in table["rows"]:
        lines.append(
            f"| {row['scenario']} | {ALGO_NAMES[row['algo']]} | "
            + " | ".join(_fmt_interval(row[k], f, "mean") for k, _, f in METRICS[:3])
            + " |"
        )
    lines += [
        "",
        "The paper's Table 1 (one run each; convergence and path on its route, success in its complex environment):",
        "",
        "| algorithm | convergence [h] | path [m] | success |",
        "|---|---|---|---|",
    ]
    for algo, p in table["paper"].items():
        lines.append(f"| {ALGO_NAMES[algo]} | {p['convergence_h']} | {p['path_length_m']} | {p['success_rate']:.1%} |")
    lines += ["", "Raw per-seed held-out success rates:", ""]
    for row in table["rows"]:
        if row["scenario"] != "all":
            vals = row["success_rate"]["per_seed"][row["scenario"]]
            lines.append(f"- {row['scenario']} / {ALGO_NAMES[row['algo']]}: " + ", ".join(f"{v:.2f}" for v in vals))
    return "\n".join(lines) + "\n"


def _csv_rows(table: dict):
    yield [
        "scenario",
        "algo",
        "metric",
        "iqm",
        "iqm_low",
        "iqm_high",
        "mean",
        "mean_low",
        "mean_high",
        "n_finite",
        "per_seed",
    ]
    for row in table["rows"]:
        for key, _, _ in METRICS:
            c = row[key]
            per_seed = [v for s in c["per_seed"].values() for v in s]
            yield [
                row["scenario"],
                row["algo"],
                key,
                c["iqm"]["point"],
                c["iqm"]["low"],
                c["iqm"]["high"],
                c["mean"]["point"],
                c["mean"]["low"],
                c["mean"]["high"],
                c["n_finite"],
                ";".join("nan" if v is None else repr(v) for v in per_seed),
            ]


def write_report(out_dir: str, verbose: bool = True, reps: int = 2000) -> dict:
    """Write ``table1.md``, ``table1.csv`` and ``table1.json`` into ``out_dir`` (the figures:
    :func:`usv_jax.analysis.report.write`)."""
    if not isinstance(reps, int) or reps < 1:
        raise ValueError(f"reps={reps!r} is invalid: bootstrap resamples must be an integer >= 1")
    table = build_table(out_dir, reps=reps)
    with open(os.path.join(out_dir, "table1.json"), "w") as f:
        json.dump(table, f, indent=1)
    with open(os.path.join(out_dir, "table1.csv"), "w", newline="") as f:
        csv.writer(f).writerows(_csv_rows(table))
    md = _markdown(table)
    with open(os.path.join(out_dir, "table1.md"), "w") as f:
        f.write(md)
    if verbose:
        print(md)
        print("wrote", ", ".join(os.path.join(out_dir, p) for p in ("table1.md", "table1.csv", "table1.json")))
    return table
