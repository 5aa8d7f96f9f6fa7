"""The comparison report of a sweep directory: the table (:mod:`usv_jax.analysis.study`)
and the figures (:mod:`usv_jax.analysis.study_plots`)."""

from __future__ import annotations

from usv_jax.analysis import study, study_plots


def write(out_dir: str, verbose: bool = True, figures: bool = True, reps: int = 2000) -> dict:
    """``table1.md/.csv/.json`` and (with ``figures``) ``fig12``-``fig15`` in ``out_dir``."""
    table = study.write_report(out_dir, verbose=verbose, reps=reps)
    if figures:
        paths = study_plots.plot_all(out_dir, reps=max(100, reps // 10))
        if verbose:
            print("wrote", *paths)  # plot_all's paths already lie in out_dir
    return table
