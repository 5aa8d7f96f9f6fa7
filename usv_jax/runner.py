"""``usv_jax.train``: the host loop with the standard callbacks, the one way runs are made
(the command line, the sweep and notebooks all call it).

Composition: :func:`usv_jax.training.loop.train` with held-out evaluation
(:class:`usv_jax.evaluation.EvalCallback`), TensorBoard scalars when
``cfg.tensorboard`` (:class:`usv_jax.training.callbacks.TensorBoard`), the run's plots
(:class:`usv_jax.analysis.run_plots.PlotCallback`), and any ``callbacks`` of the caller
(after the standard ones).
"""

from __future__ import annotations

from usv_jax.training import loop
from usv_jax.training.runs import read_config


def train(
    cfg, out_dir: str | None = None, resume: bool = False, verbose: bool = True, plots: bool = True, callbacks=()
):
    """Train ``cfg`` into ``out_dir`` (``resume``: continue the run there); returns the
    summary, or None if the run was asked to stop early (Ctrl-C or a callback)."""
    from usv_jax.evaluation import EvalCallback
    from usv_jax.training import distributed

    if not distributed.is_primary():  # another process writes the run's files (and runs the callbacks)
        return loop.train(cfg, out_dir, resume=resume, callbacks=(), verbose=verbose)
    effective = read_config(out_dir) if resume else cfg
    pieces = [EvalCallback()]
    if effective.tensorboard:
        from usv_jax.training.callbacks import TensorBoard

        pieces.append(TensorBoard())
    if plots:
        from usv_jax.analysis.run_plots import PlotCallback

        pieces.append(PlotCallback())
    return loop.train(cfg, out_dir, resume=resume, callbacks=[*pieces, *callbacks], verbose=verbose)
