"""The Table-1 study's settings, in one place (used by ``table1.py`` and ``ablations.py``).

On top of each algorithm's preset: 750,000 environment steps and 256 boats per seed for
every algorithm, the learning rates that ``tune.sh`` picked (grid {3e-4, 1e-3}, 2 seeds,
600k steps on paper_simple), and 16-step SAC rollouts (256 boats x 16 steps per update,
8 gradient steps of 512), which keep SAC's cost per env step near PPO's.
"""

TOTAL_STEPS = 750_000
NUM_BOATS = 256
OVERRIDES = (
    "lstm_ppo:agent.lr=0.001",
    "ppo:agent.lr=0.0003",
    "a2c:agent.lr=0.0003",
    "sac:agent.lr=0.0003",
    "sac:agent.rollout_len=16",
)


def sweep_config(**changes):
    """The study's :class:`usv_jax.sweep.SweepConfig` (``changes`` replace its fields)."""
    from usv_jax.sweep import SweepConfig

    base = dict(total_steps=TOTAL_STEPS, num_boats=NUM_BOATS, overrides=OVERRIDES)
    base.update(changes)
    return SweepConfig(**base)
