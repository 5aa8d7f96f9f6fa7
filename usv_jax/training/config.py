"""Run configuration: which env, which algorithm with which hyperparameters, how many seeds.

``TrainConfig`` is host-side (it names things and sizes the run); the numeric
hyperparameters live in the algorithm's config (``PPOConfig`` or ``SACConfig``), a flax
struct whose leaves can be vmapped.  Configs round-trip through JSON
(:func:`to_dict` / :func:`from_dict`) and take dotted overrides such as
``agent.lr=1e-3`` or ``env.n_rays=90`` (:func:`apply_overrides`).

Presets (:func:`preset`):
- ``lstm_ppo``: the paper's LSTM-PPO: LSTM 128 in front of 3 x 128 actor and critic MLPs,
  with RND curiosity (weight 0.05; ``agent.use_rnd=false`` switches it off);
- ``ppo``: the same PPO with the MLP actor-critic and no curiosity;
- ``a2c``: :func:`usv_jax.agents.a2c.a2c_config`;
- ``sac``: :class:`usv_jax.agents.sac.SACConfig` defaults.
"""

from __future__ import annotations

import dataclasses
import json

from usv_jax import _validation as V
from usv_jax.agents import a2c, ppo, sac
from usv_jax.dynamics.disturbances import Disturbance
from usv_jax.world import scenarios as scn

ALGOS = ("lstm_ppo", "ppo", "a2c", "sac")


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Everything needed to build the training env (and its held-out evaluation env)."""

    scenario: str = "paper_simple"
    pool_size: int = 64
    pool_seed: int = 0
    obs_mode: str = "ego"
    ray_velocity: bool = False
    n_rays: int = 180
    fov_deg: float = 180.0
    max_range: float = 50.0
    distance_mode: str = "progress"
    substeps: int = 2
    goal_cue_steps: int | None = None
    lidar_noise_std: float = 0.0
    lidar_dropout: float = 0.0
    max_steps: int = 400
    success_radius: float = 8.0
    current_x: float = 0.0
    current_y: float = 0.0
    wind_x: float = 0.0
    wind_y: float = 0.0

    def make(self, scenario_seeds=None, allow_eval_seeds: bool = False, scenario: str | None = None):
        """(USVEnv, EnvParams).  With ``scenario_seeds``, a pool of exactly those seeds."""
        from usv_jax.env import USVEnv

        env = USVEnv(scenario or self.scenario, pool_size=self.pool_size, pool_seed=self.pool_seed,
                     scenario_seeds=scenario_seeds, obs_mode=self.obs_mode,
                     ray_velocity=self.ray_velocity, n_rays=self.n_rays, fov_deg=self.fov_deg,
                     max_range=self.max_range, distance_mode=self.distance_mode, substeps=self.substeps,
                     allow_eval_seeds=allow_eval_seeds, goal_cue_steps=self.goal_cue_steps,
                     lidar_noise_std=self.lidar_noise_std, lidar_dropout=self.lidar_dropout)
        params = env.default_params.replace(
            max_steps=self.max_steps, success_radius=self.success_radius,
            disturbance=Disturbance(current_x=self.current_x, current_y=self.current_y,
                                    wind_x=self.wind_x, wind_y=self.wind_y))
        return env, params

    def make_eval(self, suite: str):
        """The held-out suite ``suite`` of :data:`~usv_jax.world.scenarios.EVAL_SUITES`."""
        if suite not in scn.EVAL_SUITES:
            raise ValueError(f"suite={suite!r} is unknown: choose one of {sorted(scn.EVAL_SUITES)}")
        family, seeds = scn.EVAL_SUITES[suite]
        return self.make(scenario_seeds=seeds, allow_eval_seeds=True, scenario=family)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    algo: str = "lstm_ppo"
    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    agent: object = None  # PPOConfig or SACConfig; None: the algorithm's preset
    seeds: int = 1  # trained together, vmapped
    seed: int = 0  # seed i of the run uses PRNG key fold_in(key(seed), i)
    log_every: int = 10  # updates per jitted chunk (one progress line and metrics row each)
    eval_every: int = 5  # chunks between held-out evaluations (0: only at the end)
    eval_suite: str | None = None  # None: the suite named like the scenario, if any
    eval_episodes: int = 50
    checkpoint_every: int = 5  # chunks between checkpoints (and always at the end)
    shard: bool = True  # with several devices, split seeds or boats over them (training/sharding.py)

    def __post_init__(self):
        if self.algo not in ALGOS:
            raise ValueError(f"TrainConfig.algo={self.algo!r} is invalid: choose one of {ALGOS}")
        if self.agent is None:
            object.__setattr__(self, "agent", default_agent(self.algo))
        want = sac.SACConfig if self.algo == "sac" else ppo.PPOConfig
        if not isinstance(self.agent, want):
            raise ValueError(f"TrainConfig.agent is a {type(self.agent).__name__}: algo {self.algo!r} "
                             f"needs a {want.__name__}")
        V.integers("TrainConfig", self, ("seeds", "log_every", "eval_episodes", "checkpoint_every"))
        V.integers("TrainConfig", self, ("seed", "eval_every"), minimum=0)
        scn.family_of(self.env.scenario)
        suite = self.suite
        if suite is not None and suite not in scn.EVAL_SUITES:
            raise ValueError(f"TrainConfig.eval_suite={suite!r} is unknown: choose one of "
                             f"{sorted(scn.EVAL_SUITES)}")

    @property
    def suite(self) -> str | None:
        if self.eval_suite is not None:
            return self.eval_suite
        return self.env.scenario if self.env.scenario in scn.EVAL_SUITES else None


def default_agent(algo: str):
    if algo == "lstm_ppo":
        return ppo.PPOConfig(network="lstm", use_rnd=True, rnd_weight=0.05, embed=64, epochs=2,
                             minibatches=4, num_boats=1024, rollout_len=32, lr=5e-4, ent_coef=0.0)
    if algo == "ppo":
        return ppo.PPOConfig(network="mlp", use_rnd=False, epochs=2, minibatches=4, num_boats=1024,
                             rollout_len=32, lr=5e-4)
    if algo == "a2c":
        return a2c.a2c_config(num_boats=1024)
    return sac.SACConfig()


def preset(algo: str, **changes) -> TrainConfig:
    """The preset for ``algo`` with top-level fields replaced by ``changes``."""
    return TrainConfig(algo=algo, **changes)


def to_dict(cfg: TrainConfig) -> dict:
    d = dataclasses.asdict(cfg)
    d["agent"] = {f.name: getattr(cfg.agent, f.name) for f in dataclasses.fields(cfg.agent)}
    return json.loads(json.dumps(d))


def _coerce(cls, values: dict, owner: str):
    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = {}
    for k, v in values.items():
        if k not in fields:
            raise ValueError(f"{owner}.{k} is not a field: choose one of {sorted(fields)}")
        out[k] = tuple(v) if isinstance(v, list) else v
    return cls(**out)


def from_dict(d: dict) -> TrainConfig:
    d = dict(d)
    algo = d.get("algo", "lstm_ppo")
    agent_cls = sac.SACConfig if algo == "sac" else ppo.PPOConfig
    base = default_agent(algo)
    agent_values = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    agent_values.update(d.pop("agent", None) or {})
    env = _coerce(EnvConfig, d.pop("env", None) or {}, "env")
    return _coerce(TrainConfig, dict(d, env=env, agent=_coerce(agent_cls, agent_values, "agent")), "config")


def _parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_overrides(cfg: TrainConfig, overrides) -> TrainConfig:
    """Apply ``section.field=value`` strings (value parsed as JSON, else kept a string)."""
    d = to_dict(cfg)
    for item in overrides or ():
        if "=" not in item:
            raise ValueError(f"override {item!r} is invalid: write field=value, e.g. agent.lr=1e-3")
        path, value = item.split("=", 1)
        keys = path.strip().split(".")
        node = d
        for k in keys[:-1]:
            if not isinstance(node.get(k), dict):
                raise ValueError(f"override {item!r}: {k!r} is not a section (agent, env)")
            node = node[k]
        if keys[-1] not in node:
            raise ValueError(f"override {item!r}: {path!r} is not a field; fields: {sorted(node)}")
        node[keys[-1]] = _parse_value(value)
    return from_dict(d)


def make_algorithm(cfg: TrainConfig, env, env_params):
    module = sac if cfg.algo == "sac" else ppo
    return module.make_algorithm(cfg.agent, env, env_params)
