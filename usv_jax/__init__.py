"""usv-jax: JAX-native, end-to-end vectorised RL for USV obstacle avoidance."""

import os as _os

# XLA:CPU in jax 0.10.2 can deadlock (0% CPU, never returns) when executing some of our
# vmapped-over-seeds programs with its concurrency-optimised scheduler; reproduced with
# ``jax.jit(jax.vmap(algo.init))`` and fixed by this flag.  It must be set before the CPU
# backend starts, so it is added here unless the user already chose a value.
_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler"
if _FLAG not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + f" {_FLAG}=false").strip()

from usv_jax.env import EnvParams, EnvState, USVEnv  # noqa: E402
from usv_jax.training.loop import train  # noqa: E402


def evaluate(run_dir: str, suite=None, episodes: int = 50, record: bool = True) -> dict:
    """Evaluate a run directory on a held-out suite; see :func:`usv_jax.evaluation.evaluate`."""
    from usv_jax.evaluation import evaluate as _evaluate

    return _evaluate(run_dir, suite, episodes, record)


__version__ = "0.1.0"
__all__ = ["EnvParams", "EnvState", "USVEnv", "evaluate", "train", "__version__"]
