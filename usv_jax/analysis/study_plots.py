"""Figures of a sweep directory, after the paper's Figs. 12-15.

- ``fig12_learning_curves.png``: held-out success rate and training return of every
  algorithm against environment steps per seed and against wall seconds, IQM over seeds
  with the 95% bootstrap band, one row pair per scenario;
- ``fig13_trajectories.png``: the algorithms' tracks (seed 0 of each) on the first
  scenario of a held-out suite;
- ``fig14_complex_tracks.png``: LSTM-PPO's successful (green) and failed (red) tracks,
  all seeds, on the complex suite scenarios where most seeds failed (the first ones when
  none failed);
- ``fig15_training_progress.png``: LSTM-PPO's track (seed 0) after increasing amounts of
  training, from the run's ``eval_history``, on the first recorded suite scenario that
  the final policy solves (the first scenario if it solves none).
"""

from __future__ import annotations

import glob
import os

import numpy as np

from usv_jax.analysis import stats
from usv_jax.analysis.plots import plot_scenario, plot_trajectory
from usv_jax.analysis.run_plots import _by_seed, plt, read_csv
from usv_jax.analysis.study import ALGO_NAMES, load_sweep

COLORS = {"lstm_ppo": "tab:blue", "ppo": "tab:orange", "sac": "tab:green", "a2c": "tab:red"}


def _iqm_band(ax, xs, grid, label, color, reps=300):
    pts = [
        stats.stratified_bootstrap(grid[:, j], stats.iqm, reps=reps)
        if np.isfinite(grid[:, j]).any()
        else (np.nan, np.nan, np.nan)
        for j in range(grid.shape[1])
    ]
    mid, lo, hi = (np.array(v) for v in zip(*pts))
    ax.plot(xs, mid, color=color, label=label, lw=1.6)
    ax.fill_between(xs, lo, hi, color=color, alpha=0.2, lw=0)


def _scenario_axes(ax, family, scenario_seed, title):
    from usv_jax.world.scenarios import make_scenario, scenario_obstacles

    sc = make_scenario(family, int(scenario_seed))
    return plot_scenario(ax, scenario_obstacles(sc), sc.start, sc.goal, area=sc.area, title=title)


def _tracks(run_dir):
    path = os.path.join(run_dir, "eval_tracks.npz")
    return np.load(path) if os.path.exists(path) else None


def _finite(xy):
    return xy[np.isfinite(xy[:, 0])]


def fig12_learning_curves(out_dir, spec, runs, reps=300):
    scenarios = [s for s in spec["scenarios"] if any((s, a) in runs for a in spec["algos"])]
    fig, axes = plt.subplots(2 * len(scenarios), 2, figsize=(11, 4.2 * len(scenarios)), dpi=120, squeeze=False)
    for i, scenario in enumerate(scenarios):
        for algo in spec["algos"]:
            if (scenario, algo) not in runs:
                continue
            d = runs[(scenario, algo)]["dir"]
            e, m = read_csv(os.path.join(d, "eval_curve.csv")), read_csv(os.path.join(d, "metrics.csv"))
            for col, x in enumerate(("env_steps", "wall_s")):
                if e:
                    _iqm_band(axes[2 * i, col], *_by_seed(e, x, "success_rate"), ALGO_NAMES[algo], COLORS[algo], reps)
                if m:
                    _iqm_band(
                        axes[2 * i + 1, col], *_by_seed(m, x, "episode_return"), ALGO_NAMES[algo], COLORS[algo], reps
                    )
        for col, xlabel in enumerate(("environment steps per seed", f"wall time [s], {spec['seeds']} seeds together")):
            axes[2 * i, col].set_ylabel(f"{scenario}\nheld-out success")
            axes[2 * i, col].set_ylim(-0.02, 1.02)
            axes[2 * i + 1, col].set_ylabel(f"{scenario}\ntraining return")
            axes[2 * i + 1, col].set_xlabel(xlabel)
    axes[0, 0].legend(fontsize=8, loc="upper left")
    fig.suptitle("IQM over seeds, 95% stratified-bootstrap band")
    fig.tight_layout()
    return _save(fig, out_dir, "fig12_learning_curves.png")


def fig13_trajectories(out_dir, spec, runs, scenario="paper_simple", episode=0):
    from usv_jax.world.scenarios import EVAL_SUITES

    data = {
        a: t for a in spec["algos"] if (scenario, a) in runs and (t := _tracks(runs[(scenario, a)]["dir"])) is not None
    }
    if not data:
        return None
    have = list(data)
    seeds = data[have[0]]["scenario_seeds"]
    fig, ax = plt.subplots(figsize=(6, 7), dpi=130)
    _scenario_axes(ax, EVAL_SUITES[scenario][0], seeds[episode], f"{scenario} held-out #{int(seeds[episode])}, seed 0")
    for a in have:
        ok = data[a]["success"][0, episode] > 0.5
        plot_trajectory(
            ax,
            _finite(data[a]["tracks"][0, :, episode]),
            color=COLORS[a],
            label=f"{ALGO_NAMES[a]} ({'reached' if ok else 'failed'})",
        )
    fig.tight_layout()
    return _save(fig, out_dir, "fig13_trajectories.png")


def fig14_complex_tracks(out_dir, spec, runs, scenario="paper_complex", algo="lstm_ppo", panels=4):
    from usv_jax.world.scenarios import EVAL_SUITES

    data = _tracks(runs[(scenario, algo)]["dir"]) if (scenario, algo) in runs else None
    if data is None:
        return None
    tracks, success, seeds = data["tracks"], data["success"], data["scenario_seeds"]
    n_episodes = min(tracks.shape[2], len(seeds))
    failures = (success[:, :n_episodes] < 0.5).sum(0)
    order = np.argsort(-failures, kind="stable")[:panels]
    fig, axes = plt.subplots(1, len(order), figsize=(4 * len(order), 5), dpi=120, squeeze=False)
    for ax, j in zip(axes[0], order):
        _scenario_axes(
            ax, EVAL_SUITES[scenario][0], seeds[j], f"#{int(seeds[j])}: {failures[j]}/{tracks.shape[0]} seeds failed"
        )
        for s in range(tracks.shape[0]):
            plot_trajectory(
                ax, _finite(tracks[s, :, j]), color="tab:green" if success[s, j] > 0.5 else "tab:red", lw=1.0, alpha=0.8
            )
    fig.suptitle(f"{ALGO_NAMES[algo]} on {scenario}: successful (green) and failed (red) tracks, all seeds")
    fig.tight_layout()
    return _save(fig, out_dir, "fig14_complex_tracks.png")


def fig15_training_progress(out_dir, spec, runs, scenario="paper_simple", algo="lstm_ppo", stages=4):
    from usv_jax.world.scenarios import EVAL_SUITES

    if (scenario, algo) not in runs:
        return None
    files = sorted(glob.glob(os.path.join(runs[(scenario, algo)]["dir"], "eval_history", "update_*.npz")))
    if not files:
        return None
    picks = sorted({files[int(round(i))] for i in np.linspace(0, len(files) - 1, min(stages, len(files)))})
    final = np.load(files[-1])["success"][0]
    episode = int(np.argmax(final > 0.5)) if (final > 0.5).any() else 0
    seeds = EVAL_SUITES[scenario][1]
    fig, ax = plt.subplots(figsize=(6, 7), dpi=130)
    _scenario_axes(
        ax,
        EVAL_SUITES[scenario][0],
        seeds[episode],
        f"{ALGO_NAMES[algo]}, {scenario} held-out #{seeds[episode]}, seed 0",
    )
    for path, color in zip(picks, ("tab:orange", "gold", "tab:cyan", "tab:blue")):
        h = np.load(path)
        ok = h["success"][0, episode] > 0.5
        plot_trajectory(
            ax,
            _finite(h["tracks"][0, :, episode]),
            color=color,
            label=f"after {int(h['env_steps']):,} steps ({'reached' if ok else 'failed'})",
        )
    fig.tight_layout()
    return _save(fig, out_dir, "fig15_training_progress.png")


def _save(fig, out_dir, name):
    path = os.path.join(out_dir, name)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_all(out_dir: str, reps: int = 300) -> list:
    spec, runs = load_sweep(out_dir)
    figs = (
        fig12_learning_curves(out_dir, spec, runs, reps),
        fig13_trajectories(out_dir, spec, runs),
        fig14_complex_tracks(out_dir, spec, runs),
        fig15_training_progress(out_dir, spec, runs),
    )
    return [p for p in figs if p]
