"""The run directory: its files, reading a finished or stopped run back, CSV and JSON I/O.

A run directory holds ``config.json`` (the resolved config), ``metrics.csv`` (one row per
seed per chunk), ``checkpoints/`` (orbax), ``summary.json`` at the end, and whatever the
run's callbacks write (``eval_curve.csv``, ``eval.json``, plots, TensorBoard events).
"""

from __future__ import annotations

import csv
import json
import math
import os

import jax
import jax.numpy as jnp

from usv_jax.training import config as config_lib
from usv_jax.training.checkpoint import Checkpointer

CONFIG, METRICS, SUMMARY, CHECKPOINTS = "config.json", "metrics.csv", "summary.json", "checkpoints"
EVAL_CURVE = "eval_curve.csv"  # written by usv_jax.evaluation.EvalCallback


def seed_keys(cfg):
    """Seed ``i`` of a run trains from ``fold_in(key(cfg.seed), i)``."""
    return jax.vmap(lambda i: jax.random.fold_in(jax.random.key(cfg.seed), i))(jnp.arange(cfg.seeds))


def build(cfg):
    """(env, env_params, algorithm) of a config."""
    env, env_params = cfg.env.make()
    return env, env_params, config_lib.make_algorithm(cfg, env, env_params)


def read_config(run_dir: str):
    path = os.path.join(run_dir, CONFIG)
    if not os.path.exists(path):
        raise ValueError(f"{path} does not exist: {run_dir!r} is not a run directory")
    return config_lib.from_dict(read_json(path))


def load_run(run_dir: str, step: int | None = None):
    """(config, algorithm, per-seed train state) of the latest (or ``step``) checkpoint."""
    cfg = read_config(run_dir)
    _, _, algo = build(cfg)
    like = jax.eval_shape(jax.vmap(algo.init), seed_keys(cfg))
    ckpt = Checkpointer(os.path.join(run_dir, CHECKPOINTS))
    if ckpt.latest_step() is None and step is None:
        raise ValueError(f"{run_dir!r} has no checkpoint yet: train it first (or resume it)")
    state, _ = ckpt.restore(like, step)
    return cfg, algo, state


def read_json(path: str):
    try:
        with open(path) as f:
            return json.load(f)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not valid JSON ({e}): restore it or start a new run") from None


def _finite_or_none(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite_or_none(v) for v in x]
    return x


def write_json(path: str, data):
    """Strict JSON (NaN and infinities written as null), replaced atomically."""
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(_finite_or_none(data), f, indent=2, allow_nan=False)
    os.replace(tmp, path)


def append_rows(path: str, header, rows):
    """Append CSV ``rows``, writing ``header`` first if the file is new."""
    new = not os.path.exists(path)
    with open(path, "a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(header)
        w.writerows(rows)


def truncate_rows(path: str, column: str, max_value: int):
    """Keep the rows of CSV ``path`` whose ``column`` is at most ``max_value`` (the rows
    logged up to the checkpoint a run resumes from).  A damaged file is refused with a
    ValueError naming it, and left as it is."""
    if not os.path.exists(path):
        return
    damaged = ValueError(f"{path} is damaged (a garbled row): restore it from a copy, or start a new run")
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except (csv.Error, UnicodeDecodeError):
        raise damaged from None
    if not rows:
        return
    header, body = rows[0], rows[1:]
    if column not in header:
        raise ValueError(f"{path} has no column {column!r}: it is not a file of this run")
    i = header.index(column)
    try:
        keep = [r for r in body if int(r[i]) <= max_value]
    except (ValueError, IndexError):
        raise damaged from None
    if any(len(r) != len(header) for r in keep):
        raise damaged
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        csv.writer(f).writerows([header, *keep])
    os.replace(tmp, path)
