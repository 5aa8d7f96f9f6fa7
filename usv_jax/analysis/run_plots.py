"""Figures of a run directory: learning curves and held-out evaluation tracks.

``plot_run(run_dir)`` writes ``learning_curves.png`` (training return and success against
environment steps and wall seconds, mean over seeds with the min-max band across seeds,
plus the held-out success curve) and, when ``eval_tracks.npz`` exists,
``eval_trajectories.png`` (tracks of the first seed on the first suite scenarios, green
when successful, red otherwise).
"""

from __future__ import annotations

import csv
import os

import matplotlib

matplotlib.use(matplotlib.get_backend() if os.environ.get("DISPLAY") else "Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from usv_jax.analysis.plots import plot_scenario, plot_trajectory  # noqa: E402
from usv_jax.training.callbacks import Callback  # noqa: E402


def read_csv(path: str) -> dict:
    """Columns of a CSV as float arrays (empty dict if missing)."""
    if not os.path.exists(path):
        return {}
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) if r[k] not in ("", "nan") else np.nan for r in rows]) for k in rows[0]}


def _by_seed(cols: dict, x: str, y: str):
    seeds = np.unique(cols["seed"])
    xs = np.unique(cols[x])
    grid = np.full((len(seeds), len(xs)), np.nan)
    for i, s in enumerate(seeds):
        m = cols["seed"] == s
        grid[i, np.searchsorted(xs, cols[x][m])] = cols[y][m]
    return xs, grid


def band(ax, xs, grid, label=None, color=None):
    """Mean over seeds with the min-max band across seeds."""
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean, lo, hi = np.nanmean(grid, 0), np.nanmin(grid, 0), np.nanmax(grid, 0)
    (line,) = ax.plot(xs, mean, label=label, color=color, lw=1.5)
    ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    return ax


def plot_learning_curves(run_dir: str):
    m = read_csv(os.path.join(run_dir, "metrics.csv"))
    e = read_csv(os.path.join(run_dir, "eval_curve.csv"))
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), dpi=120)
    for col, xkey, xlabel in ((0, "env_steps", "environment steps per seed"), (1, "wall_s", "wall time [s]")):
        if m:
            band(axes[0, col], *_by_seed(m, xkey, "episode_return"), label="train")
            band(axes[1, col], *_by_seed(m, xkey, "success"), label="train")
        if e:
            band(axes[1, col], *_by_seed(e, xkey, "success_rate"), label="held-out (deterministic)")
        axes[1, col].set_xlabel(xlabel)
        axes[1, col].set_ylim(-0.02, 1.02)
        axes[1, col].legend(fontsize=8, loc="lower right")
    axes[0, 0].set_ylabel("episode return")
    axes[1, 0].set_ylabel("success rate")
    fig.tight_layout()
    path = os.path.join(run_dir, "learning_curves.png")
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_eval_tracks(run_dir: str, n_scenarios: int = 4):
    path = os.path.join(run_dir, "eval_tracks.npz")
    if not os.path.exists(path):
        return None
    from usv_jax.world.scenarios import EVAL_SUITES, make_scenario, scenario_obstacles

    data = np.load(path)
    suite = str(data["suite"])
    family = EVAL_SUITES[suite][0]
    tracks, success, seeds = data["tracks"][0], data["success"][0], data["scenario_seeds"]
    n = min(n_scenarios, tracks.shape[1], len(seeds))
    fig, axes = plt.subplots(1, n, figsize=(4 * n, 5), dpi=120, squeeze=False)
    for j in range(n):
        sc = make_scenario(family, int(seeds[j]))
        ax = plot_scenario(
            axes[0, j], scenario_obstacles(sc), sc.start, sc.goal, area=sc.area, title=f"{suite} #{int(seeds[j])}"
        )
        xy = tracks[:, j]
        xy = xy[np.isfinite(xy[:, 0])]
        plot_trajectory(ax, xy, color="tab:green" if success[j] > 0.5 else "tab:red")
    fig.tight_layout()
    out = os.path.join(run_dir, "eval_trajectories.png")
    fig.savefig(out)
    plt.close(fig)
    return out


def plot_run(run_dir: str) -> list:
    return [p for p in (plot_learning_curves(run_dir), plot_eval_tracks(run_dir)) if p]


class PlotCallback(Callback):
    """Draws :func:`plot_run` at the end of a run (after the evaluation has written its files)."""

    def on_end(self, run, summary):
        plot_run(run.out_dir)
