"""The comparison study's settings, in one place (``table1.py``, ``tune.py``, ``ablations.py``).

- Budget: ``TOTAL_STEPS`` = 2,000,000 environment steps per seed for every algorithm,
  10 seeds per algorithm and scenario, each algorithm with its own preset's boats per
  seed (SAC 128, A2C 32: the regime each method is built for; PPO and LSTM-PPO 1024
  when the study ran, with tuning's pick of 256 applied on top, which has since become
  their presets' default).
- Schedules: constant learning rates for every algorithm (``COMMON``: PPO's linear decay
  to 0 is switched off), so no run is annealed to zero at an arbitrary cut and a curve
  read at any budget is the curve of a run that could have gone on.
- Evaluation: every ``EVAL_EVERY`` chunks of 65,536 env steps (the host loop's default
  chunk, ``usv_jax.training.config.CHUNK_ENV_STEPS``; every 131,072
  env steps, the same points for every algorithm), 50 episodes of the held-out suite.
- Tuning: ``tune.py`` searched 5 configurations x 2 seeds per algorithm on validation
  scenarios; its picks (``results/tuning.json``) are applied on top of the presets.
"""

import json
import os

TOTAL_STEPS = 2_000_000
SEEDS = 10
EVAL_EVERY = 2  # chunks between held-out evaluations
COMMON = {"ppo": ("agent.anneal_lr=false",), "lstm_ppo": ("agent.anneal_lr=false",), "a2c": (), "sac": ()}
TUNING = os.path.join(os.path.dirname(__file__), "results", "tuning.json")


def common_overrides(algo: str) -> tuple:
    """The study's settings for ``algo`` on top of its preset, before tuning."""
    return COMMON[algo]


def tuned_overrides(algo: str) -> tuple:
    """The configuration ``tune.py`` picked for ``algo`` (empty: the preset)."""
    if not os.path.exists(TUNING):
        return ()
    with open(TUNING) as f:
        picks = json.load(f)["picks"]
    return tuple(picks.get(algo, {}).get("overrides", ()))


def log_every(algo: str, overrides=()) -> int:
    """Updates per chunk of ``algo`` (with ``overrides``): the loop's default chunk, written
    out so that the sweep's saved settings name it."""
    from usv_jax.training import config as C

    cfg = C.apply_overrides(C.preset(algo), list(overrides))
    return C.chunk_updates(cfg.agent.steps_per_update)


def study_overrides(algos) -> tuple:
    """Per-algorithm overrides (``algo:field=value``) of the study: common, tuned, chunking."""
    out = []
    for a in algos:
        own = (*common_overrides(a), *tuned_overrides(a))
        out += [f"{a}:{o}" for o in own] + [f"{a}:log_every={log_every(a, own)}"]
    return tuple(out)


def sweep_config(algos=("lstm_ppo", "ppo", "a2c", "sac"), **changes):
    """The study's :class:`usv_jax.sweep.SweepConfig` (``changes`` replace its fields)."""
    from usv_jax.sweep import SweepConfig

    base = dict(
        algos=tuple(algos),
        seeds=SEEDS,
        total_steps=TOTAL_STEPS,
        eval_every=EVAL_EVERY,
        overrides=study_overrides(algos),
    )
    base.update(changes)
    return SweepConfig(**base)
