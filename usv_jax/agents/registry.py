"""The algorithms by name: each one's config class, its preset and its ``make_algorithm``.

A preset is a named difference from its config's defaults (the ``ppo``, ``a2c`` and
``sac`` presets are the defaults themselves; ``lstm_ppo`` is PPO with
:data:`usv_jax.agents.ppo.LSTM_PPO`).  Everything that dispatches on an algorithm's name
(configs, the command line, the study) reads this table.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from usv_jax.agents import a2c, ppo, sac


class AlgoSpec(NamedTuple):
    config_cls: type
    preset: dict  # fields that differ from config_cls's defaults
    make_algorithm: Callable  # (agent config, env, env_params) -> Algorithm
    title: str  # name in tables and figures


ALGOS = {
    "lstm_ppo": AlgoSpec(ppo.PPOConfig, ppo.LSTM_PPO, ppo.make_algorithm, "LSTM-PPO"),
    "ppo": AlgoSpec(ppo.PPOConfig, {}, ppo.make_algorithm, "PPO"),
    "a2c": AlgoSpec(a2c.A2CConfig, {}, a2c.make_algorithm, "A2C"),
    "sac": AlgoSpec(sac.SACConfig, {}, sac.make_algorithm, "SAC"),
}


def spec(algo: str, field: str = "algo") -> AlgoSpec:
    """The entry of ``algo``; a ValueError naming ``field`` if there is none."""
    if algo not in ALGOS:
        raise ValueError(f"{field}={algo!r} is invalid: choose one of {tuple(ALGOS)}")
    return ALGOS[algo]


def agent_config(algo: str, **changes):
    """The preset config of ``algo`` with ``changes`` applied."""
    s = spec(algo)
    return s.config_cls(**{**s.preset, **changes})
