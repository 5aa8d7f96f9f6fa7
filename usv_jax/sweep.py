"""``usv-jax sweep``: algorithms x scenarios, K seeds of each trained together (vmapped in
one program), then the comparison report (:mod:`usv_jax.analysis.report`).

Every run gets the same budget: ``total_steps`` environment steps per seed (and, if set,
``num_boats`` boats per seed), each algorithm at its preset plus the sweep's ``overrides``
(``agent.lr=1e-3`` for every algorithm, ``sac:agent.lr=1e-3`` for one; later ones win).
A study's own settings live with the study (``experiments/table1.sh`` passes them).  Runs
live in ``OUT/<scenario>/<algo>/`` (an ordinary run directory).  The sweep is
restartable: a run with a ``summary.json`` is skipped, a run with checkpoints resumes from
the latest, and the sweep's own settings are stored in ``OUT/sweep.json`` so a restart
with other settings is refused rather than mixed in.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time

from usv_jax import _validation as V
from usv_jax.runner import train
from usv_jax.training import config as config_lib
from usv_jax.training.checkpoint import Checkpointer
from usv_jax.training.runs import read_json, write_json
from usv_jax.world import scenarios as scn

SWEEP_FILE = "sweep.json"


def _field(default, help: str):
    return dataclasses.field(default=default, metadata={"help": help})


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    algos: tuple = _field(config_lib.ALGOS, "comma-separated algorithms")
    scenarios: tuple = _field(("paper_simple", "paper_complex"), "comma-separated scenarios with a held-out suite")
    seeds: int = _field(10, "seeds per algorithm and scenario (vmapped)")
    seed: int = _field(0, "base seed")
    total_steps: int = _field(750_000, "environment steps per seed, every algorithm")
    num_boats: int | None = _field(None, "parallel boats per seed, every algorithm (default: each preset's)")
    log_every: int | None = _field(None, "updates per chunk (None: each algorithm's default, about 65,536 env steps)")
    eval_every: int = _field(2, "chunks between held-out evaluations")
    eval_episodes: int = _field(50, "held-out episodes per evaluation")
    overrides: tuple = _field((), "section.field=value for all, algo:section.field=value for one")

    def __post_init__(self):
        object.__setattr__(self, "algos", tuple(self.algos))
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        object.__setattr__(self, "overrides", tuple(self.overrides))
        if not self.algos:
            raise ValueError("SweepConfig.algos is empty: name at least one of " + ", ".join(config_lib.ALGOS))
        for a in self.algos:
            if a not in config_lib.ALGOS:
                raise ValueError(f"SweepConfig.algos contains {a!r}: choose from {config_lib.ALGOS}")
        if not self.scenarios:
            raise ValueError("SweepConfig.scenarios is empty: name at least one scenario")
        for s in self.scenarios:
            scn.family_of(s)
            if s not in scn.EVAL_SUITES:
                raise ValueError(
                    f"SweepConfig.scenarios contains {s!r}, which has no held-out suite: "
                    f"choose from {sorted(scn.EVAL_SUITES)}"
                )
        V.integers("SweepConfig", self, ("seeds", "total_steps", "eval_every", "eval_episodes"))
        if self.log_every is not None:
            V.integers("SweepConfig", self, ("log_every",))
        if self.num_boats is not None:
            V.integers("SweepConfig", self, ("num_boats",))
        V.integers("SweepConfig", self, ("seed",), minimum=0)
        for a in self.algos:  # build every run's config now, so bad overrides fail before training
            self.run_config(a, self.scenarios[0])

    def run_config(self, algo: str, scenario: str) -> config_lib.TrainConfig:
        base = config_lib.preset(
            algo,
            env=config_lib.EnvConfig(scenario=scenario),
            seeds=self.seeds,
            seed=self.seed,
            log_every=self.log_every,
            eval_every=self.eval_every,
            eval_episodes=self.eval_episodes,
            checkpoint_every=self.eval_every,
        )
        boats = () if self.num_boats is None else (f"agent.num_boats={self.num_boats}",)
        return config_lib.apply_overrides(
            base, (f"agent.total_steps={self.total_steps}", *boats, *self.overrides_for(algo))
        )

    def overrides_for(self, algo: str) -> list:
        """The overrides that apply to ``algo``: unprefixed ones, and ``algo:field=value``."""
        out = []
        for item in self.overrides:
            head = item.split("=", 1)[0]
            if ":" in head:
                prefix, rest = item.split(":", 1)
                if prefix not in config_lib.ALGOS:
                    raise ValueError(
                        f"SweepConfig.overrides item {item!r}: prefix {prefix!r} is not one of {config_lib.ALGOS}"
                    )
                if prefix == algo:
                    out.append(rest)
            else:
                out.append(item)
        return out

    def to_dict(self) -> dict:
        return json.loads(json.dumps(dataclasses.asdict(self)))


def run_dir(out_dir: str, scenario: str, algo: str) -> str:
    return os.path.join(out_dir, scenario, algo)


def _check_or_write_spec(cfg: SweepConfig, out_dir: str):
    path = os.path.join(out_dir, SWEEP_FILE)
    want = cfg.to_dict()
    if os.path.exists(path):
        have = read_json(path)
        have_spec = {k: have.get(k) for k in want if k not in ("algos", "scenarios")}
        diff = {k: (have_spec[k], v) for k, v in want.items() if k in have_spec and have_spec[k] != v}
        if diff:
            raise ValueError(
                f"{path} was written with other settings {diff} (saved, requested): "
                "choose a new --out or the same settings"
            )
        # A restart may add algorithms or scenarios; the union is what the report covers.
        want["algos"] = list(dict.fromkeys([*have.get("algos", []), *want["algos"]]))
        want["scenarios"] = list(dict.fromkeys([*have.get("scenarios", []), *want["scenarios"]]))
        want["started"] = have.get("started")
    else:
        want["started"] = time.strftime("%Y-%m-%d %H:%M:%S")
    os.makedirs(out_dir, exist_ok=True)
    write_json(path, want)


def sweep(
    cfg: SweepConfig, out_dir: str, verbose: bool = True, report: bool = True, bootstrap_reps: int = 2000
) -> dict:
    """Train every (algorithm, scenario) of ``cfg`` not finished yet in ``out_dir``, then
    write the report.  Returns ``{(scenario, algo): status}`` with status ``"done"``
    (already finished), ``"trained"`` or ``"resumed"``."""
    log = print if verbose else (lambda *a, **k: None)
    _check_or_write_spec(cfg, out_dir)
    status = {}
    t0 = time.perf_counter()
    for scenario in cfg.scenarios:
        for algo in cfg.algos:
            d = run_dir(out_dir, scenario, algo)
            if os.path.exists(os.path.join(d, "summary.json")):
                status[(scenario, algo)] = "done"
                log(f"[sweep] {scenario}/{algo}: finished earlier, skipped")
                continue
            resume = (
                os.path.isdir(os.path.join(d, "checkpoints"))
                and Checkpointer(os.path.join(d, "checkpoints")).latest_step() is not None
            )
            log(
                f"[sweep] {scenario}/{algo}: {'resuming' if resume else 'training'} "
                f"({time.perf_counter() - t0:.0f} s into this sweep)"
            )
            # A run resumes with its own saved config: sweep.json guards the settings, and
            # the config rebuilt here may spell defaults differently from an older version's.
            train(None if resume else cfg.run_config(algo, scenario), out_dir=d, resume=resume, verbose=verbose)
            status[(scenario, algo)] = "resumed" if resume else "trained"
    if report:
        from usv_jax.analysis import report as report_lib

        report_lib.write(out_dir, verbose=verbose, reps=bootstrap_reps)
    return status
