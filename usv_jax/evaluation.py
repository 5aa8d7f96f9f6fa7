"""Deterministic evaluation of trained policies on held-out scenario suites.

Each episode starts on suite scenario ``i % len(suite)`` at rest and runs the policy's
mode (tanh of the mean, no sampling, curiosity off) until it ends or ``max_steps``.
Per episode: success, collision, out of area, timeout, steps, time to goal [s], path
length [m], straight-line distance [m], smoothness = mean |yaw rate| [deg/s] and total
heading change [deg]; with ``record`` also the track (x, y per step, NaN after the end).

:func:`evaluate` reads a run directory (config + latest checkpoint), evaluates every seed
and writes ``eval.json`` (aggregates and per-seed values) and ``eval_episodes.csv``.
"""

from __future__ import annotations

import csv
import json
import os
import warnings

import jax
import jax.numpy as jnp
import numpy as np

EPISODE_FIELDS = ("success", "collision", "out_of_area", "timeout", "steps", "time_to_goal",
                  "path_length", "straight_line", "mean_abs_yaw_rate_deg", "heading_change_deg")


def make_policy_eval(algo, env, env_params, n_episodes: int, record: bool = False):
    """Pure ``run(policy_params, key) -> dict of [n_episodes] arrays`` (plus ``track``
    [steps, n_episodes, 2] with ``record``)."""
    steps = int(env_params.max_steps)
    idx = jnp.arange(n_episodes) % env.num_scenarios

    def run(policy_params, key):
        obs, state = jax.vmap(env.reset_to, in_axes=(0, None))(idx, env_params)
        carry = algo.init_carry(n_episodes)
        zeros = jnp.zeros((n_episodes,))
        acc = {"alive": jnp.ones((n_episodes,), bool), "success": zeros, "collision": zeros,
               "out_of_area": zeros, "steps": zeros, "path_length": zeros, "heading": zeros}

        def body(c, k):
            obs, state, carry, reset, acc = c
            carry, action = algo.act(policy_params, carry, obs, reset)
            prev_psi = state.vessel.psi
            obs, state_next, _, _, _, info = env.step_batch(k, state, action, env_params)
            alive = acc["alive"]
            a = alive.astype(jnp.float32)
            dpsi = jnp.angle(jnp.exp(1j * (jnp.where(info["done"], prev_psi, state_next.vessel.psi) - prev_psi)))
            new = {"alive": alive & ~info["done"],
                   "success": acc["success"] + a * info["success"],
                   "collision": acc["collision"] + a * info["collision"],
                   "out_of_area": acc["out_of_area"] + a * info["out_of_area"],
                   "steps": acc["steps"] + a,
                   "path_length": jnp.where(alive, info["path_length"], acc["path_length"]),
                   "heading": acc["heading"] + a * jnp.abs(dpsi)}
            track = jnp.where(alive[:, None], jnp.stack([state.vessel.x, state.vessel.y], -1), jnp.nan)
            return (obs, state_next, carry, jnp.zeros_like(reset), new), (track if record else None)

        init = (obs, state, carry, jnp.ones((n_episodes,), bool), acc)
        (_, _, _, _, acc), tracks = jax.lax.scan(body, init, jax.random.split(key, steps))
        dt = env_params.dt
        out = {k: acc[k] for k in ("success", "collision", "out_of_area", "steps", "path_length")}
        out["timeout"] = 1.0 - out["success"] - out["collision"] - out["out_of_area"]
        out["time_to_goal"] = jnp.where(out["success"] > 0, out["steps"] * dt, jnp.nan)
        out["straight_line"] = jnp.linalg.norm(env.pool_goal[idx] - env.pool_start[idx, :2], axis=-1)
        out["mean_abs_yaw_rate_deg"] = jnp.degrees(acc["heading"] / jnp.maximum(out["steps"], 1.0) / dt)
        out["heading_change_deg"] = jnp.degrees(acc["heading"])
        if record:
            out["track"] = tracks
        return out

    return run


def summarise(episodes: dict) -> dict:
    """Aggregates of one seed's episodes (numpy dict of [n] arrays)."""
    s = np.asarray(episodes["success"]) > 0.5
    path = np.asarray(episodes["path_length"])
    straight = np.asarray(episodes["straight_line"])
    return {
        "success_rate": float(np.mean(s)),
        "collision_rate": float(np.mean(episodes["collision"])),
        "out_of_area_rate": float(np.mean(episodes["out_of_area"])),
        "timeout_rate": float(np.mean(episodes["timeout"])),
        "path_length_mean": float(np.mean(path[s])) if s.any() else float("nan"),
        "path_length_ratio_mean": float(np.mean(path[s] / straight[s])) if s.any() else float("nan"),
        "time_to_goal_mean": float(np.nanmean(episodes["time_to_goal"])) if s.any() else float("nan"),
        "smoothness": float(np.mean(np.asarray(episodes["mean_abs_yaw_rate_deg"]))),
        "heading_change_deg_mean": float(np.mean(episodes["heading_change_deg"])),
    }


def make_evaluator(algo, env, env_params, n_episodes: int, record: bool = False):
    """Jitted ``evaluate(policy_params_by_seed, key=None)`` for a stack of per-seed policy
    params (leading axis = seed), returning a list (per seed) of numpy episode dicts."""
    run = jax.jit(jax.vmap(make_policy_eval(algo, env, env_params, n_episodes, record), in_axes=(0, None)))

    def evaluate_seeds(policy_params_by_seed, key=None):
        key = jax.random.key(12345) if key is None else key
        out = jax.tree.map(np.asarray, run(policy_params_by_seed, key))
        return [{k: v[i] for k, v in out.items()} for i in range(out["success"].shape[0])]

    return evaluate_seeds


def evaluate_params(algo, policy_params_by_seed, env, env_params, n_episodes: int, key=None,
                    record: bool = False):
    """One-off :func:`make_evaluator` call."""
    return make_evaluator(algo, env, env_params, n_episodes, record)(policy_params_by_seed, key)


def report(per_seed, env, suite: str, out_dir: str | None = None) -> dict:
    """Aggregate per-seed episode dicts into the ``eval.json`` result; with ``out_dir`` write
    ``eval.json``, ``eval_episodes.csv`` and (when tracks were recorded) ``eval_tracks.npz``."""
    episodes = len(per_seed[0]["success"])
    seeds = [summarise(e) for e in per_seed]
    with warnings.catch_warnings():  # a metric of successful episodes is NaN for seeds with none
        warnings.simplefilter("ignore", RuntimeWarning)
        agg = {k: float(np.nanmean([s[k] for s in seeds])) for k in seeds[0]}
    result = {"suite": suite, "episodes": episodes, "seeds": len(seeds), **agg, "per_seed": seeds}
    if out_dir is not None:
        with open(os.path.join(out_dir, "eval.json"), "w") as f:
            json.dump(result, f, indent=2)
        with open(os.path.join(out_dir, "eval_episodes.csv"), "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["seed", "episode", "scenario_seed", *EPISODE_FIELDS])
            for si, e in enumerate(per_seed):
                for j in range(episodes):
                    w.writerow([si, j, env.scenario_seeds[j % env.num_scenarios],
                                *[float(e[k][j]) for k in EPISODE_FIELDS]])
        if "track" in per_seed[0]:
            np.savez_compressed(os.path.join(out_dir, "eval_tracks.npz"),
                                tracks=np.stack([e["track"] for e in per_seed]),
                                success=np.stack([e["success"] for e in per_seed]),
                                scenario_seeds=np.asarray(env.scenario_seeds), suite=suite)
    return result


def evaluate_state(cfg, algo, state, suite: str, episodes: int = 50, record: bool = True,
                   out_dir: str | None = None) -> dict:
    """Evaluate the per-seed train ``state`` of an algorithm built from ``cfg`` on the
    held-out ``suite``; see :func:`report` for what is written to ``out_dir``."""
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} is invalid: must be an integer >= 1")
    env, env_params = cfg.env.make_eval(suite)
    per_seed = evaluate_params(algo, algo.params_of(state), env, env_params, episodes, record=record)
    return report(per_seed, env, suite, out_dir)


def evaluate(run_dir: str, suite: str | None = None, episodes: int = 50, record: bool = True) -> dict:
    """Evaluate every seed of the run in ``run_dir`` (config + latest checkpoint) on the
    held-out ``suite`` (default: the run's own) and write the files of
    :func:`evaluate_state` into ``run_dir``."""
    from usv_jax.training import loop

    cfg, algo, state = loop.load_run(run_dir)
    suite = suite or cfg.suite
    if suite is None:
        raise ValueError(f"suite=None is invalid for scenario {cfg.env.scenario!r}: name one of the held-out suites")
    return evaluate_state(cfg, algo, state, suite, episodes, record, out_dir=run_dir)
