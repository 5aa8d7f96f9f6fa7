"""The host loop: jitted chunks of updates for all seeds at once, with logging, periodic
held-out evaluation, checkpoints and exact resume.

A run directory holds ``config.json`` (the resolved config), ``metrics.csv`` (one row per
seed per chunk: means over the chunk's updates of the training metrics),
``eval_curve.csv`` (held-out success etc. per seed at each evaluation),
``eval_history/`` (tracks of the first held-out episodes at each evaluation),
``checkpoints/`` (orbax), and at the end ``summary.json``, ``eval.json``,
``eval_episodes.csv``, ``eval_tracks.npz`` and the plots.

Exact resume: the train state is checkpointed between chunks and the chunking is a
function of the config alone, so a run stopped after any checkpoint and continued with
``resume=True`` executes the same compiled chunks on the same state and ends with the
same parameters, bit for bit, as an uninterrupted run (tested).

Convergence (``summary.json``): the first evaluation at which a seed's held-out success
rate reaches ``threshold`` (0.9) and stays there at every later evaluation, in env steps
(per seed) and wall seconds since the start of training (compile included).
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from usv_jax.agents.common import run_updates
from usv_jax.training import config as config_lib
from usv_jax.training.checkpoint import Checkpointer

EVAL_COLUMNS = ("success_rate", "collision_rate", "timeout_rate", "path_length_mean", "smoothness")


def _seed_keys(cfg):
    return jax.vmap(lambda i: jax.random.fold_in(jax.random.key(cfg.seed), i))(jnp.arange(cfg.seeds))


def init_seeds(algo, keys):
    """Per-seed ``init`` stacked along a leading seed axis.  One jitted init per seed rather
    than ``jit(vmap(init))``: under vmap the orthogonal initialisers become a batched QR
    (LAPACK custom call) and XLA:CPU in jax 0.10.2 intermittently deadlocked executing
    that program on 2 cores (0% CPU, never returning).  The result is the same arrays."""
    init = jax.jit(algo.init)
    states = [init(keys[i]) for i in range(keys.shape[0])]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *states)


def _build(cfg):
    env, env_params = cfg.env.make()
    return env, env_params, config_lib.make_algorithm(cfg, env, env_params)


def _write_rows(path, header, rows, mode="a"):
    new = mode == "w" or not os.path.exists(path)
    with open(path, "w" if new else "a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(header)
        w.writerows(rows)


def _truncate_csv(path, max_update):
    """Drop rows logged after the checkpoint a run resumes from."""
    if not os.path.exists(path):
        return
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if rows:
        keep = [r for r in rows[1:] if int(r[1]) <= max_update]
        _write_rows(path, rows[0], keep, mode="w")


def _nanmean(x, axis=None):
    """Mean ignoring NaN (chunks where no episode ended), NaN where nothing is left."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(x, axis=axis)


def _fmt(x, spec):
    return "   -  " if x is None or not np.isfinite(x) else format(x, spec)


def _save_eval_history(out_dir, update, env_steps, per_seed, n_tracks: int = 8):
    """Tracks of the first ``n_tracks`` held-out episodes of every seed at this evaluation
    (``eval_history/update_XXXXXX.npz``), for pictures of the policy as training goes on."""
    os.makedirs(os.path.join(out_dir, "eval_history"), exist_ok=True)
    np.savez_compressed(os.path.join(out_dir, "eval_history", f"update_{update:06d}.npz"),
                        tracks=np.stack([e["track"][:, :n_tracks] for e in per_seed]),
                        success=np.stack([e["success"][:n_tracks] for e in per_seed]),
                        update=update, env_steps=env_steps)


def convergence(eval_rows, threshold=0.9):
    """Per seed: (env_steps, wall_s) of the first evaluation from which success stays at or
    above ``threshold``; None if never.  ``eval_rows``: dicts with seed, env_steps, wall_s,
    success_rate, in time order."""
    out = {}
    for seed in sorted({r["seed"] for r in eval_rows}):
        rows = [r for r in eval_rows if r["seed"] == seed]
        hit = None
        for i, r in enumerate(rows):
            if all(q["success_rate"] >= threshold for q in rows[i:]):
                hit = {"env_steps": r["env_steps"], "wall_s": r["wall_s"]}
                break
        out[seed] = hit
    return out


def load_run(run_dir: str, step: int | None = None):
    """(config, algorithm, per-seed train state) of the latest (or ``step``) checkpoint."""
    with open(os.path.join(run_dir, "config.json")) as f:
        cfg = config_lib.from_dict(json.load(f))
    _, _, algo = _build(cfg)
    like = jax.eval_shape(jax.vmap(algo.init), _seed_keys(cfg))
    state, _ = Checkpointer(os.path.join(run_dir, "checkpoints")).restore(like, step)
    return cfg, algo, state


def train(cfg, out_dir: str | None = None, resume: bool = False, verbose: bool = True,
          stop_after_chunks: int | None = None, plots: bool = True) -> dict:
    """Train ``cfg.seeds`` seeds of ``cfg`` and return the summary (also in
    ``out_dir/summary.json``).  ``resume`` continues from the latest checkpoint in
    ``out_dir`` with the config saved there.  ``stop_after_chunks`` stops early after
    that many chunks of this call (used to test resume) and returns None."""
    log = print if verbose else (lambda *a, **k: None)
    if out_dir is None:
        out_dir = os.path.join("runs", f"{cfg.algo}_{cfg.env.scenario}_{time.strftime('%Y%m%d-%H%M%S')}")
    os.makedirs(out_dir, exist_ok=True)
    cfg_path = os.path.join(out_dir, "config.json")
    ckpt = Checkpointer(os.path.join(out_dir, "checkpoints"))
    if resume:
        if not os.path.exists(cfg_path):
            raise ValueError(f"resume=True but {cfg_path} does not exist: nothing to resume")
        with open(cfg_path) as f:
            cfg = config_lib.from_dict(json.load(f))
    else:
        if ckpt.latest_step() is not None:
            raise ValueError(f"out_dir={out_dir!r} already holds checkpoints: pass resume=True (--resume) "
                             "or choose a new directory")
        with open(cfg_path, "w") as f:
            json.dump(config_lib.to_dict(cfg), f, indent=2)

    t_start = time.perf_counter()
    env, env_params, algo = _build(cfg)
    n_updates, per_chunk = algo.num_updates, cfg.log_every
    n_chunks = math.ceil(n_updates / per_chunk)
    state = init_seeds(algo, _seed_keys(cfg))
    meta = {"chunk": 0, "wall_s": 0.0, "compile_s": 0.0, "eval_rows": []}
    if resume and ckpt.latest_step() is not None:
        state, meta = ckpt.restore(state)
        log(f"resumed from update {ckpt.latest_step()} (chunk {meta['chunk']}/{n_chunks})")
    if cfg.shard and jax.device_count() > 1:
        from usv_jax.training import sharding

        state, how = sharding.shard_state(state, cfg.seeds, cfg.agent.num_boats)
        log(f"train state laid out over {jax.device_count()} devices by {how}")
    start_update = meta["chunk"] * per_chunk
    _truncate_csv(os.path.join(out_dir, "metrics.csv"), start_update)
    _truncate_csv(os.path.join(out_dir, "eval_curve.csv"), start_update)

    suite = cfg.suite
    evaluator, last_eval_episodes = None, None
    if suite is not None:
        from usv_jax import evaluation

        # Tracks are recorded at every evaluation so the final one doubles as eval.json.
        eval_env, eval_params = cfg.env.make_eval(suite)
        evaluator = evaluation.make_evaluator(algo, eval_env, eval_params, cfg.eval_episodes, record=True)

    compiled = {}

    def chunk_fn(n):
        if n not in compiled:
            t = time.perf_counter()
            compiled[n] = jax.jit(jax.vmap(lambda s: run_updates(algo, s, n))).lower(state).compile()
            meta["compile_s"] += time.perf_counter() - t
        return compiled[n]

    wall0 = meta["wall_s"] - (time.perf_counter() - t_start)
    log(f"[{cfg.algo}] {cfg.env.scenario}: {cfg.seeds} seed(s) x {n_updates} updates x "
        f"{algo.steps_per_update} env steps ({n_updates * algo.steps_per_update:,} per seed), "
        f"chunks of {per_chunk} updates -> {out_dir}")
    done_here = 0
    for c in range(meta["chunk"], n_chunks):
        n = min(per_chunk, n_updates - c * per_chunk)
        fn = chunk_fn(n)
        t = time.perf_counter()
        state, metrics = fn(state)
        metrics = jax.tree.map(np.asarray, jax.block_until_ready(metrics))
        dt = time.perf_counter() - t
        wall = wall0 + time.perf_counter() - t_start
        update = (c * per_chunk) + n
        env_steps = int(metrics["env_steps"][0, -1])
        keys = sorted(k for k in metrics if k != "env_steps")
        means = {k: _nanmean(metrics[k], axis=1) for k in keys}
        rows = [[c + 1, update, env_steps, round(wall, 3), s, *[float(means[k][s]) for k in keys]]
                for s in range(cfg.seeds)]
        _write_rows(os.path.join(out_dir, "metrics.csv"), ["chunk", "update", "env_steps", "wall_s", "seed", *keys], rows)
        sps = cfg.seeds * n * algo.steps_per_update / dt
        line = (f"update {update:>5}/{n_updates} | {env_steps:>11,} steps/seed | {sps:>8,.0f} steps/s | "
                f"return {_fmt(_nanmean(means['episode_return']), '7.1f')} | "
                f"success {_fmt(_nanmean(means['success']), '5.3f')}")
        last = c + 1 == n_chunks
        if evaluator is not None and ((cfg.eval_every and (c + 1) % cfg.eval_every == 0) or last):
            last_eval_episodes = evaluator(algo.params_of(state))
            erows = []
            for s, episodes in enumerate(last_eval_episodes):
                summ = evaluation.summarise(episodes)
                erows.append({"update": update, "env_steps": env_steps, "wall_s": round(wall, 3), "seed": s,
                              **{k: summ[k] for k in EVAL_COLUMNS}})
            meta["eval_rows"] = meta["eval_rows"] + erows
            _save_eval_history(out_dir, update, env_steps, last_eval_episodes)
            _write_rows(os.path.join(out_dir, "eval_curve.csv"), list(erows[0]),
                        [list(r.values()) for r in erows])
            line += f" | eval success {np.mean([r['success_rate'] for r in erows]):5.3f} ({suite})"
        log(line, flush=True)
        meta["chunk"], meta["wall_s"] = c + 1, wall0 + time.perf_counter() - t_start
        if (c + 1) % cfg.checkpoint_every == 0 or last:
            ckpt.save(update, state, meta)
        done_here += 1
        if stop_after_chunks is not None and done_here >= stop_after_chunks and not last:
            if (c + 1) % cfg.checkpoint_every:
                ckpt.save(update, state, meta)
            return None

    wall = meta["wall_s"]
    final = {k: [float(x) for x in means[k]] for k in ("episode_return", "success")}
    summary = {
        "algo": cfg.algo, "scenario": cfg.env.scenario, "seeds": cfg.seeds,
        "env_steps_per_seed": n_updates * algo.steps_per_update, "updates": n_updates,
        "wall_s": wall, "compile_s": meta["compile_s"],
        "env_steps_per_s": cfg.seeds * n_updates * algo.steps_per_update / max(wall - meta["compile_s"], 1e-9),
        "final_return": float(_nanmean(final["episode_return"])), "final_return_per_seed": final["episode_return"],
        "success_rate": float(_nanmean(final["success"])), "success_rate_per_seed": final["success"],
    }
    if meta["eval_rows"]:
        last_eval = [r for r in meta["eval_rows"] if r["update"] == meta["eval_rows"][-1]["update"]]
        summary["eval_suite"] = suite
        summary["eval_success_rate"] = float(np.mean([r["success_rate"] for r in last_eval]))
        summary["eval_success_rate_per_seed"] = [r["success_rate"] for r in last_eval]
        summary["convergence_90"] = {str(k): v for k, v in convergence(meta["eval_rows"]).items()}
    from usv_jax.analysis import machine

    summary["machine"] = machine.info()
    with open(os.path.join(out_dir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    if suite is not None:
        if last_eval_episodes is None:  # resumed after the last chunk: nothing ran here
            last_eval_episodes = evaluator(algo.params_of(state))
        evaluation.report(last_eval_episodes, eval_env, suite, out_dir)
    if plots:
        from usv_jax.analysis.run_plots import plot_run

        plot_run(out_dir)
    ckpt.close()
    log(f"done in {wall:.1f} s (compile {meta['compile_s']:.1f} s): return {summary['final_return']:.1f}, "
        f"train success {summary['success_rate']:.3f}"
        + (f", held-out success {summary['eval_success_rate']:.3f}" if "eval_success_rate" in summary else ""))
    return summary
