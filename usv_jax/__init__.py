"""usv-jax: JAX-native, end-to-end vectorised RL for USV obstacle avoidance.

``from usv_jax import USVEnv`` imports the environment only; ``usv_jax.train`` (the host
loop with evaluation and plots, :mod:`usv_jax.runner`) and ``usv_jax.evaluate``
(:mod:`usv_jax.evaluation`) are imported when first used, so the env needs neither orbax
nor the training code.
"""

import os as _os

# XLA:CPU in jax 0.10.2 can deadlock (0% CPU, never returns) when executing some of our
# vmapped-over-seeds programs with its concurrency-optimised scheduler; reproduced with
# ``jax.jit(jax.vmap(algo.init))`` and fixed by this flag.  It must be set before the CPU
# backend starts, so it is added here unless the user already chose a value.
_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler"
if _FLAG not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + f" {_FLAG}=false").strip()

__version__ = "0.1.0"
__all__ = ["EnvParams", "EnvState", "USVEnv", "evaluate", "train", "__version__"]

_LAZY = {
    "EnvParams": "usv_jax.env",
    "EnvState": "usv_jax.env",
    "USVEnv": "usv_jax.env",
    "train": "usv_jax.runner",
    "evaluate": "usv_jax.evaluation",
}


def __getattr__(name):
    # PEP 562: ``import usv_jax.policy`` (an exported policy, jax only) imports nothing else.
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'usv_jax' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_LAZY])
