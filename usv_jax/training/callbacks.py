"""The pieces the host loop is made of, as callbacks (brax's ``progress_fn``, rejax's
``eval_callback``): each sees the run at its start, after every chunk, and at its end.

- :class:`Callback`: the three hooks, all optional;
- :class:`MetricsCSV`: ``metrics.csv``, one row per seed per chunk;
- :class:`ProgressLog`: one progress line per chunk;
- :class:`Checkpointing`: the whole train state every ``checkpoint_every`` chunks and at
  the end (a run asked to stop is checkpointed by the loop itself);
- :class:`TensorBoard`: the ``metrics.csv`` values as TensorBoard scalars
  (``tensorboardX``, the ``tensorboard`` extra).

A callback keeps what it must carry across a resume in ``run.meta`` (saved with every
checkpoint) and may add fields to the summary in ``on_end``.  Evaluation and plots are
callbacks too, defined above this layer (:mod:`usv_jax.evaluation`,
:mod:`usv_jax.analysis.run_plots`) and composed by :func:`usv_jax.runner.train`.
"""

from __future__ import annotations

import os

import numpy as np

from usv_jax.training import runs


class Callback:
    def on_start(self, run) -> None:
        """Before the first chunk of this call (``run.resumed`` says whether it resumes)."""

    def on_chunk(self, run, chunk) -> None:
        """After each chunk: ``chunk`` has the per-seed means and the progress line so far."""

    def on_end(self, run, summary: dict) -> None:
        """After the last chunk; may add fields to ``summary`` before it is written."""


def fmt(x, spec: str) -> str:
    return "   -  " if x is None or not np.isfinite(x) else format(x, spec)


class MetricsCSV(Callback):
    def on_start(self, run):
        self.path = os.path.join(run.out_dir, runs.METRICS)
        if run.resumed:
            runs.truncate_rows(self.path, "update", run.start_update)

    def on_chunk(self, run, chunk):
        keys = sorted(chunk.means)
        rows = [
            [
                chunk.index,
                chunk.update,
                chunk.env_steps,
                round(chunk.wall_s, 3),
                s,
                *[float(chunk.means[k][s]) for k in keys],
            ]
            for s in range(run.cfg.seeds)
        ]
        runs.append_rows(self.path, ["chunk", "update", "env_steps", "wall_s", "seed", *keys], rows)


class ProgressLog(Callback):
    def __init__(self, verbose: bool = True):
        self.verbose = verbose

    def on_chunk(self, run, chunk):
        if self.verbose:
            print(" | ".join(chunk.line), flush=True)


class Checkpointing(Callback):
    def on_chunk(self, run, chunk):
        if chunk.due(run.cfg.checkpoint_every):
            run.checkpoint(chunk.update)


class TensorBoard(Callback):
    """Writes every ``metrics.csv`` column (mean over seeds, and per seed) under
    ``out_dir/tensorboard`` with the env steps per seed as the step."""

    def on_start(self, run):
        try:
            from tensorboardX import SummaryWriter
        except ImportError:
            raise ValueError("tensorboard=true needs tensorboardX: pip install 'usv-jax[tensorboard]'") from None
        self.writer = SummaryWriter(os.path.join(run.out_dir, "tensorboard"))

    def on_chunk(self, run, chunk):
        for k, v in chunk.means.items():
            v = np.asarray(v, float)
            if np.isfinite(v).any():
                self.writer.add_scalar(f"train/{k}", float(np.nanmean(v)), chunk.env_steps)
            for s, x in enumerate(v):
                if run.cfg.seeds > 1 and np.isfinite(x):
                    self.writer.add_scalar(f"train_seed{s}/{k}", float(x), chunk.env_steps)
        for k, v in chunk.extra.items():
            self.writer.add_scalar(k, float(v), chunk.env_steps)
        self.writer.flush()

    def on_end(self, run, summary):
        self.writer.close()
