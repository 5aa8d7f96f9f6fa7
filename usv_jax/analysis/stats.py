"""Aggregate statistics over seeds, after Agarwal et al. (2021), "Deep RL at the edge of the
statistical precipice" (the ``rliable`` protocol), written in numpy.

Scores come as a list of per-task arrays of per-seed values (a task is a scenario), so a
run count may differ between tasks.  The point estimate is the interquartile mean (IQM:
the mean of the middle 50% of all runs, ``trim_mean(x, 0.25)``) or the plain mean; the
95% interval is the percentile interval of a *stratified* bootstrap, which resamples
seeds with replacement within each task independently, so every replicate keeps each
task's share of runs.

NaN entries (a metric undefined for a seed, e.g. path length with no successful episode)
are dropped before aggregating; the number of finite values is reported beside it.
"""

from __future__ import annotations

import numpy as np


def trimmed_mean(x, proportion: float = 0.25) -> float:
    """Mean of ``x`` after removing ``floor(proportion * n)`` values from each end (as
    ``scipy.stats.trim_mean``); NaN for an empty input."""
    x = np.sort(np.asarray(x, dtype=np.float64).ravel())
    n = x.size
    if n == 0:
        return float("nan")
    cut = int(proportion * n)
    return float(np.mean(x[cut : n - cut]))


def iqm(x) -> float:
    """Interquartile mean of the finite values of ``x``."""
    x = np.asarray(x, dtype=np.float64).ravel()
    return trimmed_mean(x[np.isfinite(x)], 0.25)


def mean(x) -> float:
    x = np.asarray(x, dtype=np.float64).ravel()
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if x.size else float("nan")


def _tasks(scores_by_task):
    if isinstance(scores_by_task, np.ndarray) and scores_by_task.ndim == 1:
        scores_by_task = [scores_by_task]
    tasks = [np.asarray(t, dtype=np.float64).ravel() for t in scores_by_task]
    if not tasks or any(t.size == 0 for t in tasks):
        raise ValueError("scores_by_task must hold at least one task with at least one run")
    return tasks


def _percentile_interval(replicates, confidence):
    finite = replicates[np.isfinite(replicates)]
    if finite.size == 0:
        return float("nan"), float("nan")
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(finite, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def stratified_bootstrap(
    scores_by_task, statistic=iqm, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """(point, low, high): ``statistic`` of all runs pooled, and the percentile interval
    of ``statistic`` over ``reps`` stratified resamples."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence={confidence!r} is invalid: must lie in (0, 1)")
    tasks = _tasks(scores_by_task)
    rng = np.random.default_rng(seed)
    point = statistic(np.concatenate(tasks))
    reps_values = np.empty(reps)
    for r in range(reps):
        reps_values[r] = statistic(np.concatenate([t[rng.integers(0, t.size, t.size)] for t in tasks]))
    return (point, *_percentile_interval(reps_values, confidence))


def _prob_greater(x, y) -> float:
    """P(X > Y) + P(X = Y) / 2 for a random run of each (the Mann-Whitney U / (n m))."""
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        return float("nan")
    diff = x[:, None] - y[None, :]
    return float(np.mean((diff > 0) + 0.5 * (diff == 0)))


def probability_of_improvement(
    scores_x_by_task, scores_y_by_task, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """(point, low, high) of P(X > Y): the chance that a run of X scores higher than a run
    of Y on the same task, averaged over tasks, with a stratified-bootstrap interval
    (runs of X and Y resampled independently within each task)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence={confidence!r} is invalid: must lie in (0, 1)")
    xs, ys = _tasks(scores_x_by_task), _tasks(scores_y_by_task)
    if len(xs) != len(ys):
        raise ValueError(f"X has {len(xs)} tasks and Y has {len(ys)}: they must match")
    rng = np.random.default_rng(seed)

    def stat(xs_, ys_):
        vals = [_prob_greater(x, y) for x, y in zip(xs_, ys_)]
        return mean(vals)

    point = stat(xs, ys)
    reps_values = np.array(
        [
            stat([x[rng.integers(0, x.size, x.size)] for x in xs], [y[rng.integers(0, y.size, y.size)] for y in ys])
            for _ in range(reps)
        ]
    )
    return (point, *_percentile_interval(reps_values, confidence))
