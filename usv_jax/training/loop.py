"""The host loop: jitted chunks of updates for all seeds at once, composed with callbacks.

:func:`train` reads like the loop it is: open (or resume) the run directory, build and
initialise (or restore) the per-seed train state, compile a chunk, then for every chunk run
it and hand the result to the callbacks (metrics CSV, evaluation, progress line,
checkpoints, ...), and at the end write the summary.  What each piece does lives in
:mod:`usv_jax.training.callbacks`; the standard composition with held-out evaluation and
plots is :func:`usv_jax.runner.train`.

Exact resume: the train state is checkpointed between chunks and the chunking is a
function of the config alone, so a run stopped after any checkpoint and continued with
``resume=True`` executes the same compiled chunks on the same state and ends with the
same parameters, bit for bit, as an uninterrupted run (tested).  A callback (or SIGINT)
can ask the run to stop: it stops after the chunk in progress, with a checkpoint.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import threading
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from usv_jax import machine
from usv_jax.agents.common import run_updates
from usv_jax.training import compile_cache, distributed, program_cache, runs
from usv_jax.training import config as config_lib
from usv_jax.training.callbacks import Checkpointing, MetricsCSV, ProgressLog, fmt
from usv_jax.training.checkpoint import Checkpointer


def init_seeds(algo, keys):
    """Per-seed ``init`` stacked along a leading seed axis.  One jitted init per seed rather
    than ``jit(vmap(init))``: under vmap the orthogonal initialisers become a batched QR
    (LAPACK custom call) and XLA:CPU in jax 0.10.2 intermittently deadlocked executing
    that program on 2 cores (0% CPU, never returning).  The result is the same arrays."""
    init = jax.jit(algo.init)
    states = [init(keys[i]) for i in range(keys.shape[0])]
    # One program stacks every leaf (leaf by leaf, eager stacks compile one per shape).
    return jax.jit(lambda states: jax.tree.map(lambda *xs: jnp.stack(xs), *states))(states)


# Metrics that count up over the run: a chunk reports their value at its last update.
CUMULATIVE_METRICS = ("grad_steps",)


def nanmean(x, axis=None):
    """Mean ignoring NaN (chunks where no episode ended), NaN where nothing is left."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(x, axis=axis)


@dataclasses.dataclass
class Run:
    """What callbacks see of a run.  ``meta`` is saved with every checkpoint."""

    cfg: config_lib.TrainConfig
    out_dir: str
    algo: object
    env: object
    env_params: object
    resumed: bool
    checkpointer: Checkpointer
    meta: dict
    state: object = None
    stop_requested: bool = False

    @property
    def start_update(self) -> int:
        """Updates done before this call (what a resumed run's files are cut back to)."""
        return self.meta["update"]

    def checkpoint(self, update: int):
        self.checkpointer.save(update, self.state, self.meta)

    def request_stop(self):
        """Stop after the chunk in progress (with a checkpoint); ``train`` returns None."""
        self.stop_requested = True


@dataclasses.dataclass
class Chunk:
    index: int  # chunks done, this one included
    update: int  # updates done
    env_steps: int  # per seed
    wall_s: float  # since the run started, compile and earlier sessions included
    means: dict  # metric -> [seeds] mean over the chunk's updates
    last: bool
    line: list  # progress-line fields; callbacks append theirs
    extra: dict = dataclasses.field(default_factory=dict)  # scalars callbacks computed (e.g. evaluation)

    def due(self, every: int) -> bool:
        """Whether something done every ``every`` chunks (0: only at the end) is due now."""
        return self.last or bool(every and self.index % every == 0)


def _changes(saved, wanted) -> dict:
    """Dotted field -> (saved, wanted) where two configs differ."""

    def flat(d, prefix=""):
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    a, b = flat(config_lib.to_dict(saved)), flat(config_lib.to_dict(wanted))
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def open_run(cfg, out_dir: str, resume: bool) -> tuple:
    """(config, checkpointer).  A new run writes its config into an empty directory (or one
    holding only the files of a run that died before its first checkpoint); a resumed run
    reads its config, and ``cfg`` (if given) may differ from it only by a larger
    ``agent.total_steps``: the run is then extended to the new budget."""
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise ValueError(f"out_dir={out_dir!r} is a file: choose a directory")
    config_path = os.path.join(out_dir, runs.CONFIG)
    if not resume and os.path.isdir(out_dir) and os.listdir(out_dir) and not os.path.exists(config_path):
        raise ValueError(
            f"out_dir={out_dir!r} is not empty and holds no run ({runs.CONFIG} is missing): "
            "choose a new or empty directory"
        )
    os.makedirs(out_dir, exist_ok=True)
    ckpt = Checkpointer(os.path.join(out_dir, runs.CHECKPOINTS))
    if resume:
        saved = runs.read_config(out_dir)
        if cfg is None:
            return saved, ckpt
        changes = _changes(saved, cfg)
        steps = changes.pop("agent.total_steps", None)
        if changes:
            listed = ", ".join(f"{k} {a!r} -> {b!r}" for k, (a, b) in changes.items())
            raise ValueError(
                f"resume: only agent.total_steps may change (to extend the run); {out_dir} was trained with "
                f"other settings: {listed}"
            )
        if steps is not None:
            if steps[1] < steps[0]:
                raise ValueError(
                    f"resume: agent.total_steps={steps[1]} is below the run's {steps[0]}: a run can be extended, "
                    "not shortened"
                )
            runs.write_json(config_path, config_lib.to_dict(cfg))
            summary = os.path.join(out_dir, runs.SUMMARY)
            if os.path.exists(summary):  # kept beside, under the budget it summarised
                os.replace(summary, os.path.join(out_dir, f"summary_{steps[0]}_steps.json"))
        return cfg, ckpt
    if ckpt.latest_step() is not None:
        raise ValueError(
            f"out_dir={out_dir!r} already holds checkpoints: pass resume=True (--resume) or choose a new directory"
        )
    for stale in (runs.METRICS, runs.EVAL_CURVE):  # rows of a run that died before its first checkpoint
        if os.path.exists(os.path.join(out_dir, stale)):
            os.remove(os.path.join(out_dir, stale))
    runs.write_json(config_path, config_lib.to_dict(cfg))
    return cfg, ckpt


def summarise(run: Run) -> dict:
    cfg, algo, meta = run.cfg, run.algo, run.meta
    steps = algo.num_updates * algo.steps_per_update
    nan = [float("nan")] * cfg.seeds  # a checkpoint of an earlier version has no final means
    final = meta.get("final_means") or {"episode_return": nan, "success": nan}
    return {
        "algo": cfg.algo,
        "scenario": cfg.env.scenario,
        "seeds": cfg.seeds,
        "env_steps_per_seed": steps,
        "updates": algo.num_updates,
        "wall_s": meta["wall_s"],
        "compile_s": meta["compile_s"],
        "chunk_program": meta.get("chunk_program"),  # traced, exported or loaded (program_cache)
        "env_steps_per_s": cfg.seeds * steps / max(meta["wall_s"] - meta["compile_s"], 1e-9),
        "final_return": float(nanmean(final["episode_return"])),
        "final_return_per_seed": final["episode_return"],
        "success_rate": float(nanmean(final["success"])),
        "success_rate_per_seed": final["success"],
        "machine": machine.info(),
    }


class _StopOnSigint:
    """Turns the first Ctrl-C into a stop request (the run checkpoints and returns); a
    second one interrupts at once."""

    def __init__(self, run: Run):
        self.run = run

    def __enter__(self):
        main = threading.current_thread() is threading.main_thread()
        self.previous = signal.getsignal(signal.SIGINT) if main else None
        if self.previous is signal.default_int_handler:  # only in the main thread, untouched
            signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.run.stop_requested:
            raise KeyboardInterrupt
        print("interrupt: stopping after this chunk, with a checkpoint (Ctrl-C again to abort)", flush=True)
        self.run.request_stop()

    def __exit__(self, *exc):
        if self.previous is signal.default_int_handler:
            signal.signal(signal.SIGINT, self.previous)


def train(cfg, out_dir: str | None = None, resume: bool = False, callbacks=(), verbose: bool = True):
    """Train ``cfg.seeds`` seeds of ``cfg`` into ``out_dir`` and return the summary (also
    in ``summary.json``), or None if a callback or Ctrl-C stopped the run early.
    ``resume`` continues from the latest checkpoint with the config saved there (``cfg``
    None), or extends it to ``cfg``'s larger ``agent.total_steps``.  ``callbacks`` run
    after the metrics CSV and before the progress line and checkpoint."""
    t_start = time.perf_counter()
    cache = compile_cache.enable()
    # Several processes (distributed.initialize): process 0 alone opens, reads and writes the
    # run directory and tells the others the config, the restored state and when to stop.
    multi, primary = distributed.active(), distributed.is_primary()
    if out_dir is None:
        out_dir = os.path.join("runs", f"{cfg.algo}_{cfg.env.scenario}_{time.strftime('%Y%m%d-%H%M%S')}")
    ckpt = None
    if primary:
        cfg, ckpt = open_run(cfg, out_dir, resume)
    if multi:
        cfg = config_lib.from_dict(distributed.broadcast_json(config_lib.to_dict(cfg) if primary else None))
    env, env_params, algo = runs.build(cfg)
    n_updates, per_chunk = algo.num_updates, cfg.updates_per_chunk
    meta = {"chunk": 0, "update": 0, "wall_s": 0.0, "compile_s": 0.0}
    run = Run(cfg, out_dir, algo, env, env_params, resume, ckpt, meta)
    log = print if verbose and primary else (lambda *a, **k: None)

    # Initialise, or restore the latest checkpoint.
    run.state = init_seeds(algo, runs.seed_keys(cfg))
    if distributed.agree(primary and resume and ckpt.latest_step() is not None):
        if primary:
            run.state, run.meta = ckpt.restore(run.state)
            run.meta.setdefault("update", run.meta["chunk"] * per_chunk)  # checkpoints of earlier versions
        run.state = distributed.broadcast(run.state)
        run.meta = distributed.broadcast_json(run.meta)
        log(f"resumed from update {run.meta['update']} of {n_updates}")
    if cfg.shard and jax.device_count() > 1:
        from usv_jax.training import sharding

        run.state, how = sharding.shard_state(run.state, cfg.seeds, cfg.agent.num_boats)
        where = f"{jax.process_count()} processes, " if multi else ""
        log(f"train state laid out over {where}{jax.device_count()} devices by {how}")

    pieces = [MetricsCSV(), *callbacks, ProgressLog(verbose), Checkpointing()] if primary else []
    for p in pieces:
        p.on_start(run)

    compiled = {}

    def chunk_fn(n):  # the last chunk may be shorter: a second program
        if n not in compiled:
            t = time.perf_counter()
            compiled[n], run.meta["chunk_program"] = program_cache.compile_state_step(
                jax.vmap(lambda s: run_updates(algo, s, n)),
                run.state,
                {"config": config_lib.to_dict(cfg), "updates": n},
                None if cache is None else os.path.join(cache, "programs"),
            )
            run.meta["compile_s"] += time.perf_counter() - t
        return compiled[n]

    wall0 = run.meta["wall_s"] - (time.perf_counter() - t_start)
    log(
        f"[{cfg.algo}] {cfg.env.scenario}: {cfg.seeds} seed(s) x {n_updates} updates x "
        f"{algo.steps_per_update} env steps ({n_updates * algo.steps_per_update:,} per seed), "
        f"chunks of {per_chunk} updates -> {out_dir}"
    )
    with _StopOnSigint(run):
        while run.meta["update"] < n_updates:
            done = run.meta["update"]
            n = min(per_chunk, n_updates - done)
            fn = chunk_fn(n)
            t = time.perf_counter()
            run.state, metrics = fn(run.state)
            metrics = distributed.gather(metrics) if multi else jax.tree.map(np.asarray, jax.block_until_ready(metrics))
            dt = time.perf_counter() - t
            means = {
                k: v[:, -1] if k in CUMULATIVE_METRICS else nanmean(v, axis=1)
                for k, v in metrics.items()
                if k != "env_steps"
            }
            wall = wall0 + time.perf_counter() - t_start
            chunk = Chunk(
                run.meta["chunk"] + 1,
                done + n,
                int(metrics["env_steps"][0, -1]),
                wall,
                means,
                done + n == n_updates,
                [],
            )
            chunk.line += [
                f"update {chunk.update:>5}/{n_updates}",
                f"{chunk.env_steps:>11,} steps/seed",
                f"{cfg.seeds * n * algo.steps_per_update / dt:>8,.0f} steps/s",
                f"return {fmt(nanmean(means['episode_return']), '7.1f')}",
                f"success {fmt(nanmean(means['success']), '5.3f')}",
            ]
            run.meta.update(
                chunk=chunk.index,
                update=chunk.update,
                wall_s=wall,
                final_means={k: [float(x) for x in means[k]] for k in ("episode_return", "success")},
            )
            # Callbacks see the whole state on the host: with several processes it is
            # gathered (by all of them) where process 0 checkpoints or evaluates (the
            # schedules of Checkpointing and EvalCallback).
            training_state = run.state
            gathered = multi and (chunk.due(cfg.checkpoint_every) or chunk.due(cfg.eval_every))
            if gathered:
                run.state = distributed.gather(training_state)
            for p in pieces:
                p.on_chunk(run, chunk)
            if distributed.agree(run.stop_requested) and not chunk.last:
                if multi and not gathered:
                    run.state = distributed.gather(training_state)
                if primary:
                    if ckpt.latest_step() != chunk.update:  # not a checkpoint_every chunk
                        run.checkpoint(chunk.update)
                    ckpt.close()
                log(f"stopped after update {chunk.update}: resume with the same out_dir and resume=True")
                return None
            run.state = training_state

    run.state = distributed.gather(run.state)
    summary = summarise(run)
    if not primary:
        return summary
    for p in pieces:
        p.on_end(run, summary)
    runs.write_json(os.path.join(out_dir, runs.SUMMARY), summary)
    ckpt.close()
    log(
        f"done in {summary['wall_s']:.1f} s (compile {summary['compile_s']:.1f} s): return "
        f"{summary['final_return']:.1f}, train success {summary['success_rate']:.3f}"
        + (f", held-out success {summary['eval_success_rate']:.3f}" if "eval_success_rate" in summary else "")
    )
    return summary
