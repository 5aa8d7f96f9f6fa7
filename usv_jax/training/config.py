"""Run configuration: which env, which algorithm with which hyperparameters, how many seeds.

Each setting has one default, in one place:

- the env's constructor settings are :class:`usv_jax.env.USVEnv`'s keyword arguments:
  :class:`EnvConfig`'s fields are generated from that signature, with its defaults;
  ``EnvConfig.params`` holds the ``EnvParams`` leaves that differ from
  ``env.default_params``, by dotted path (``max_steps``, ``disturbance.current_x``,
  ``reward.w_collision``);
- the algorithms' hyperparameters are their config classes' defaults, and a preset is a
  named difference from them (:mod:`usv_jax.agents.registry`);
- the run's own settings are :class:`TrainConfig`'s fields.

Configs round-trip through JSON (:func:`to_dict` / :func:`from_dict`) and take dotted
overrides such as ``agent.lr=1e-3``, ``env.n_rays=90`` or ``env.max_steps=200``
(:func:`apply_overrides`); every value is coerced to its field's type or refused with a
message naming the field.  Every field carries a one-line ``help`` (``metadata``), which
the command line shows.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import math

from usv_jax import _validation as V
from usv_jax.agents import registry
from usv_jax.env import EnvParams, USVEnv
from usv_jax.world import scenarios as scn

ALGOS = tuple(registry.ALGOS)

# USVEnv keywords that a run config does not set: the pool of a held-out suite is chosen
# by ``make_eval``, never by the user.
_NOT_CONFIG = ("self", "scenario_seeds", "allow_eval_seeds")
# Training devices that a held-out suite never uses, whatever training did: targets keep
# course and speed, and a broken rule does not end an episode.
_EVAL_OPTIONS = {"target_yield": 0.0, "end_on_violation": False}


def _field(default, help: str):
    return dataclasses.field(default=default, metadata={"help": help})


class _EnvConfigMethods:
    def __post_init__(self):
        scn.family_of(self.scenario)
        if not isinstance(self.params, dict):
            raise ValueError(f"env.params={self.params!r} is invalid: a mapping of EnvParams paths to values")
        object.__setattr__(self, "params", {k: _coerce_param(k, v) for k, v in self.params.items()})

    def options(self) -> dict:
        """The USVEnv keyword arguments of this config."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "params"}

    def make(self, scenario_seeds=None, allow_eval_seeds: bool = False, scenario: str | None = None, **changes):
        """(USVEnv, EnvParams).  With ``scenario_seeds``, a pool of exactly those seeds;
        ``changes`` replace options of this config (as ``make_eval`` does)."""
        options = dict(self.options(), scenario=scenario or self.scenario, **changes)
        env = USVEnv(**options, scenario_seeds=scenario_seeds, allow_eval_seeds=allow_eval_seeds)
        params = env.default_params
        for path, value in self.params.items():
            params = _replace_path(params, path.split("."), value)
        return env, params

    def for_evaluation(self):
        """This config as the held-out suites use it: its target vessels keep course and
        speed (``target_yield`` 0) and a broken rule does not end an episode
        (``end_on_violation`` False), whatever training used."""
        return dataclasses.replace(self, **_EVAL_OPTIONS)

    def make_eval(self, suite: str):
        """The held-out suite ``suite`` of :data:`~usv_jax.world.scenarios.EVAL_SUITES`, with
        :meth:`for_evaluation`'s options."""
        if suite not in scn.EVAL_SUITES:
            raise ValueError(f"suite={suite!r} is unknown: choose one of {sorted(scn.EVAL_SUITES)}")
        family, seeds = scn.EVAL_SUITES[suite]
        return self.for_evaluation().make(scenario_seeds=seeds, allow_eval_seeds=True, scenario=family)


def _env_fields():
    out = []
    for name, p in inspect.signature(USVEnv.__init__).parameters.items():
        if name not in _NOT_CONFIG:
            out.append((name, p.annotation, _field(p.default, f"USVEnv({name}=...), see its docstring")))
    out.append(
        (
            "params",
            dict,
            dataclasses.field(
                default_factory=dict, metadata={"help": "EnvParams leaves by dotted path, e.g. max_steps"}
            ),
        )
    )
    return out


EnvConfig = dataclasses.make_dataclass("EnvConfig", _env_fields(), bases=(_EnvConfigMethods,), frozen=True)
EnvConfig.__doc__ = (
    "Everything needed to build the training env and its held-out evaluation env: "
    "USVEnv's keyword arguments (same names and defaults) and EnvParams overrides."
)
EnvConfig.__module__ = __name__


@functools.cache
def _default_env_params() -> EnvParams:
    return EnvParams()  # immutable, so one instance serves every lookup


def _param_leaf(path: str):
    """The default value of the EnvParams leaf at dotted ``path``; a clear error if none."""
    node = _default_env_params()
    for i, key in enumerate(path.split(".")):
        names = [f.name for f in dataclasses.fields(node)] if dataclasses.is_dataclass(node) else []
        if key not in names:
            where = ".".join(path.split(".")[:i]) or "EnvParams"
            raise ValueError(f"env.{path} is not a field: {where} has {sorted(names)}")
        node = getattr(node, key)
    if dataclasses.is_dataclass(node):
        raise ValueError(
            f"env.{path} is a section, not a field: set one of its fields, e.g. "
            f"env.{path}.{dataclasses.fields(node)[0].name}"
        )
    return node


def _coerce_param(path: str, value):
    return coerce(f"env.{path}", value, _param_leaf(path))


def _replace_path(node, keys, value):
    if len(keys) == 1:
        return dataclasses.replace(node, **{keys[0]: value})
    return dataclasses.replace(node, **{keys[0]: _replace_path(getattr(node, keys[0]), keys[1:], value)})


_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


def coerce(name: str, value, default):
    """``value`` (parsed JSON or a string from the command line) as the type of ``default``;
    a ``ValueError`` naming ``name`` where it cannot be one."""

    def bad(what):
        return ValueError(f"{name}={value!r} is invalid: {what}")

    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        if isinstance(value, (str, int)) and str(value).strip().lower() in _TRUE + _FALSE:
            return str(value).strip().lower() in _TRUE
        raise bad("must be true or false")
    if isinstance(default, int):
        if isinstance(value, bool):
            raise bad("must be an integer")
        if isinstance(value, str):
            try:
                value = float(value) if any(c in value.lower() for c in ".en") else int(value)
            except ValueError:
                raise bad("must be an integer") from None
        if isinstance(value, float):
            if not math.isfinite(value) or value != int(value):
                raise bad("must be a finite integer")
            value = int(value)
        if not isinstance(value, int):
            raise bad("must be an integer")
        return value
    if isinstance(default, float):
        if isinstance(value, bool):
            raise bad("must be a number")
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise bad("must be a number") from None
        if not math.isfinite(value):
            raise bad("must be finite")
        return value
    if isinstance(default, tuple):
        if isinstance(value, str):
            value = _parse_value(value)
        if not isinstance(value, (list, tuple)):
            raise bad("must be a list, e.g. [128,128]")
        return tuple(coerce(f"{name}[{i}]", v, default[0]) if default else v for i, v in enumerate(value))
    if isinstance(default, str):
        if not isinstance(value, str):
            raise bad("must be a string")
        return value
    return value


def _prototype(f):
    """A value of the type of dataclass field ``f``: its default, or for an optional field
    whose default is None (``int | None`` ...), a value of the other type."""
    default = _default(f)
    if default is not None:
        return default
    hint = str(f.type)
    for name, proto in (("bool", False), ("int", 0), ("float", 0.0), ("str", "")):
        if hint.startswith(name):
            return proto
    return None


def coerce_field(owner: str, f, value):
    """``value`` for dataclass field ``f`` (None allowed where the field's default is None)."""
    if _default(f) is None and value in (None, "null", "None", "none"):
        return None
    return coerce(f"{owner}.{f.name}", value, _prototype(f))


CHUNK_ENV_STEPS = 65_536  # env steps per seed in a default chunk (one progress line, the eval grid's unit)


def chunk_updates(steps_per_update: int) -> int:
    """Updates per default chunk of an algorithm whose update takes ``steps_per_update``
    env steps per seed."""
    return max(1, CHUNK_ENV_STEPS // steps_per_update)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A run: algorithm, env, agent hyperparameters and the host loop's settings."""

    algo: str = _field("lstm_ppo", "algorithm preset")
    env: EnvConfig = dataclasses.field(default_factory=EnvConfig, metadata={"help": "env settings"})
    agent: object = dataclasses.field(default=None, metadata={"help": "the algorithm's config; None: its preset"})
    seeds: int = _field(1, "seeds trained together (vmapped)")
    seed: int = _field(0, "seed i of the run uses PRNG key fold_in(key(seed), i)")
    log_every: int | None = _field(
        None,
        "updates per jitted chunk (one progress line and metrics row each); None: as many as make "
        f"about {CHUNK_ENV_STEPS:,} env steps per seed",
    )
    eval_every: int = _field(2, "chunks between held-out evaluations (0: only at the end)")
    eval_suite: str | None = _field(None, "held-out suite; default: the one named like the scenario")
    eval_episodes: int = _field(50, "held-out episodes per evaluation")
    keep_policies: bool = _field(
        False,
        "also save every seed's policy at every held-out evaluation (policies/update_XXXXXX/), "
        "to choose a checkpoint afterwards on other suites (usv_jax.evaluation.kept_policies)",
    )
    checkpoint_every: int = _field(5, "chunks between checkpoints (and always at the end)")
    shard: bool = _field(True, "with several devices, split seeds or boats over them")
    tensorboard: bool = _field(False, "also write the metrics as TensorBoard scalars (extra 'tensorboard')")

    def __post_init__(self):
        spec = registry.spec(self.algo, "TrainConfig.algo")
        if self.agent is None:
            object.__setattr__(self, "agent", registry.agent_config(self.algo))
        if not isinstance(self.agent, spec.config_cls):
            raise ValueError(
                f"TrainConfig.agent is a {type(self.agent).__name__}: algo {self.algo!r} "
                f"needs a {spec.config_cls.__name__}"
            )
        V.integers("TrainConfig", self, ("seeds", "eval_episodes", "checkpoint_every"))
        if self.log_every is not None:
            V.integers("TrainConfig", self, ("log_every",))
        V.integers("TrainConfig", self, ("seed", "eval_every"), minimum=0)
        for name in ("keep_policies", "shard", "tensorboard"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"TrainConfig.{name}={getattr(self, name)!r} is invalid: must be true or false")
        suite = self.suite
        if suite is not None and suite not in scn.EVAL_SUITES:
            raise ValueError(f"TrainConfig.eval_suite={suite!r} is unknown: choose one of {sorted(scn.EVAL_SUITES)}")

    @property
    def updates_per_chunk(self) -> int:
        """``log_every``, or by default the updates that make about :data:`CHUNK_ENV_STEPS`
        env steps per seed (at least one): a chunk of every algorithm is then about as
        long in env steps, whatever its update's size."""
        if self.log_every is not None:
            return self.log_every
        return chunk_updates(self.agent.steps_per_update)

    @property
    def suite(self) -> str | None:
        if self.eval_suite is not None:
            return self.eval_suite
        return self.env.scenario if self.env.scenario in scn.EVAL_SUITES else None


def preset(algo: str, **changes) -> TrainConfig:
    """The preset for ``algo`` with top-level fields replaced by ``changes``."""
    return TrainConfig(algo=algo, **changes)


def make_algorithm(cfg: TrainConfig, env, env_params):
    return registry.spec(cfg.algo).make_algorithm(cfg.agent, env, env_params)


def to_dict(cfg: TrainConfig) -> dict:
    d = dataclasses.asdict(cfg)
    d["agent"] = {f.name: getattr(cfg.agent, f.name) for f in dataclasses.fields(cfg.agent)}
    return json.loads(json.dumps(d))


def _build(cls, values: dict, owner: str, base=None, **fixed):
    """``cls`` from ``values`` (field -> value, each coerced to its field's type) and
    ``fixed`` (taken as they are); the missing fields from ``base`` or the defaults."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = {}
    for k, v in values.items():
        if k not in fields:
            raise ValueError(f"{owner}.{k} is not a field: choose one of {sorted(fields)}")
        out[k] = coerce_field(owner, fields[k], v)
    out.update(fixed)
    return cls(**out) if base is None else dataclasses.replace(base, **out)


def _default(f):
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else None


def _env_from_dict(values: dict) -> EnvConfig:
    """EnvConfig from JSON.  Keys that are not USVEnv keywords are EnvParams paths (this
    also reads the run directories of earlier versions, whose EnvConfig listed
    ``max_steps``, ``success_radius`` and ``current_x`` ... by hand)."""
    values = dict(values)
    params = dict(values.pop("params", None) or {})
    names = {f.name for f in dataclasses.fields(EnvConfig)}
    legacy = {
        "current_x": "disturbance.current_x",
        "current_y": "disturbance.current_y",
        "wind_x": "disturbance.wind_x",
        "wind_y": "disturbance.wind_y",
    }
    for k in [k for k in values if k not in names]:
        v = values.pop(k)
        path = legacy.get(k, k)
        if v != _param_leaf(path):  # defaults need no entry
            params[path] = v
    return _build(EnvConfig, values, "env", params=params)


# Agent fields of earlier versions, when A2C ran through the PPO code: the value each had
# to have for the run to mean what it means now (None: any value; the field was unused).
_LEGACY_AGENT = {
    "lstm_ppo": {"loss": "ppo"},
    "ppo": {"loss": "ppo"},
    "a2c": {
        "loss": "a2c",
        "epochs": 1,
        "minibatches": 1,
        "clip_value": False,
        "use_rnd": False,
        "clip_eps": None,
        "rnd_weight": None,
        "rnd_gamma": None,
        "rnd_coef": None,
    },
}


def _migrate_agent(algo: str, values: dict) -> dict:
    values = dict(values)
    current = {f.name for f in dataclasses.fields(registry.spec(algo).config_cls)}
    for k, want in _LEGACY_AGENT.get(algo, {}).items():
        if k in values and k not in current:
            v = values.pop(k)
            if want is not None and v != want:
                raise ValueError(
                    f"agent.{k}={v!r} is from an earlier version and cannot be loaded: only "
                    f"{want!r} means what {algo!r} means now"
                )
    return values


def from_dict(d: dict) -> TrainConfig:
    """The config saved by :func:`to_dict` (or by an earlier version; see ``_LEGACY_AGENT``)."""
    d = dict(d)
    algo = d.pop("algo", "lstm_ppo")
    agent = _build(
        registry.spec(algo).config_cls,
        _migrate_agent(algo, d.pop("agent", None) or {}),
        "agent",
        base=registry.agent_config(algo),
    )
    env = _env_from_dict(d.pop("env", None) or {})
    return _build(TrainConfig, d, "config", algo=algo, env=env, agent=agent)


def _parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_overrides(cfg: TrainConfig, overrides) -> TrainConfig:
    """Apply ``section.field=value`` strings (``agent.lr=1e-3``, ``env.n_rays=90``,
    ``env.disturbance.current_x=0.5``, ``seeds=4``).  Values are parsed as JSON where they
    are JSON, then coerced to the field's type."""
    d = to_dict(cfg)
    for item in overrides or ():
        if "=" not in item:
            raise ValueError(f"override {item!r} is invalid: write field=value, e.g. agent.lr=1e-3")
        path, text = item.split("=", 1)
        keys = path.strip().split(".")
        value = _parse_value(text)
        if keys[0] == "env" and len(keys) > 1 and keys[1] not in d["env"]:
            d["env"].setdefault("params", {})[".".join(keys[1:])] = value
            continue
        if keys[:2] == ["env", "params"] and len(keys) > 2:
            d["env"]["params"][".".join(keys[2:])] = value
            continue
        node = d
        for k in keys[:-1]:
            if not isinstance(node.get(k), dict):
                raise ValueError(f"override {item!r}: {k!r} is not a section (agent, env)")
            node = node[k]
        if keys[-1] not in node:
            raise ValueError(f"override {item!r}: {path!r} is not a field; fields: {sorted(node)}")
        node[keys[-1]] = value
    return from_dict(d)
