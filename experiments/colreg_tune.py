#!/usr/bin/env python
"""Weights of the COLREG reward terms, chosen on validation scenarios only.

Each configuration trains 2 seeds (100 and 101, apart from the study's 0-4) x 2M env
steps on ``colreg_mixed`` with the study's recipe for the algorithm (``protocol.py``:
constant learning rate, the tuned boats per seed) and ``env.ray_velocity=true``, and is
evaluated on the 50 validation scenarios ``colreg_mixed_val`` (never on a test suite,
never on ``imazu``).  The pick: the highest mean compliance rate among the configurations
whose validation success is at least ``MIN_SUCCESS``.  Results go to
``experiments/results/colreg/tuning.json``, which ``colreg_study.py`` reads.

The paper reward (all COLREG weights 0) is one of the configurations, and a pick must
beat its validation compliance; if none does, ``tuning.json`` holds no pick and
``colreg_study.py`` refuses to train COLREG-reward pieces.

History (2026-12-15; PPO, seeds 100 and 101, ``colreg_mixed_val``; the terms changed
while the search ran, and the earlier forms are not reproducible with the current code).
The two study rows are the study's paper-reward and yaw-rate pieces evaluated on the
validation suite; the others were each ``usv-jax train --algo ppo --scenario colreg_mixed
--seeds 2 --seed 100 --total-steps 2e6 --num-boats 256 --eval-every 0 --eval-suite
colreg_mixed_val --set agent.anneal_lr=false env.ray_velocity=true
env.reward.colreg_port=P env.reward.colreg_stand_on=S env.reward.colreg_cpa=C``, the
learning configuration this script builds (it also evaluates and checkpoints every 2
chunks on the way, which ``--eval-every 0`` did not):

| form of the terms | weights port / stand-on / cpa | success | compliance | head-on | give-way | stand-on |
|---|---|---|---|---|---|---|
| paper reward (the study's 5 seeds) | 0 / 0 / 0 | 0.94 | 0.448 | 0.678 | 0.689 | 0.000 |
| on the yaw rate (the study's 5 seeds) | 1 / 1 / 0.5 | - | 0.459 | 0.771 | 0.758 | 0.000 |
| on the heading, stand-on flat inside 5 deg | 0.5 / 0.5 / 0.5 | 0.95 | 0.307 | 0.357 | 0.563 | 0.000 |
| the same | 1 / 2 / 0.5 | 0.89 | 0.505 | 0.724 | 0.646 | 0.000 |
| stand-on growing from 0 deg | 1 / 2 / 0.5 | 0.91 | 0.436 | 0.400 | 0.498 | 0.000 |
| latch until abaft the beam (held overtaken encounters for ever) | 1 / 2 / 0.5 | 0.73 | 0.125 | - | - | - |
| latch fixed (the current code) | 1 / 2 / 0.5 | 0.89 | 0.288 | 0.000 | 0.080 | 0.000 |

No form or weighting taught PPO to stand on (every stand-on encounter: "course not
held"), and the stronger ones made it turn to port first in give-way and head-on
encounters.  What to try next: the single-encounter families first (``colreg_crossing``
with one target, where the rules never conflict) as a curriculum, the latched encounter
type in the observation, and LSTM-PPO, whose paper-reward policies were the most
compliant on ``imazu``.

Found since (2026-12-17, ``experiments/colreg_standon.py``, COLREG_STUDY.md "Why stand-on
encounters are lost"): stand-on encounters begin about 19 steps into an episode, while own ship is
still accelerating from rest, and her first drift past 5 deg comes with the target beyond
the lidar's range in 64% of them; so the next change is to the scenarios (own ship under
way at the start) and the observation (targets out to the encounter range), not the weights.

On the scenarios as they are now (2026-12-18: own ship under way at 2 m/s from the start,
lidar out to 120 m), ``python experiments/colreg_tune.py --out runs/colreg_tune --algos
ppo`` (2-core Intel Xeon, 47 min beside another job) gave on ``colreg_mixed_val``:

| weights port / stand-on / cpa | success | compliance | head-on | give-way | stand-on | overtaking | overtaken |
|---|---|---|---|---|---|---|---|
| 0 / 0 / 0 (paper reward) | 0.98 | 0.456 | 0.611 | 0.431 | 0.000 | 0.971 | 0.000 |
| 1 / 2 / 0.5 | 0.80 | 0.378 | 0.000 | 0.504 | 0.000 | 0.843 | 0.000 |

and so no pick (``tuning.json``).  Stand-on compliance stayed 0.0 with the target in sight
from the start: ``python experiments/colreg_standon.py RUN --suite colreg_crossing_val`` on
the paper-reward run found every encounter entered at step 1 (range 103 m) and the heading
past 5 deg 2 steps later (at 101 m, none beyond the lidar), own ship speeding up from 2.0 to
2.7 m/s; on the COLREG-reward run, the same 2 steps, and own ship slowing to 0.18 m/s by
step 40 (it learned to wait: the CPA term costs every close pass).  So the start and the
sight were not what stopped it.  What is left untried: the target's own course and speed
in the observation (the lidar gives one closing speed per ray, from which a feed-forward
policy cannot tell a target crossing ahead from one it will pass), or the latched
encounter type; and LSTM-PPO, which can integrate the rays over time.

With the target list in the observation (``env.target_obs=ais_encounter``: each target's
relative position, velocity and course, and its latched encounter type; 2026-12-18, same
command with ``--configs ais_encounter_paper,ais_encounter_p1_s2_c0.5``, 2-core Intel
Xeon, 41 min beside the test suite):

| weights port / stand-on / cpa | success | compliance | head-on | give-way | stand-on | overtaking | overtaken |
|---|---|---|---|---|---|---|---|
| 0 / 0 / 0 (paper reward) | 0.95 | 0.482 | 0.591 | 0.532 | 0.000 | 0.957 | 0.000 |
| 1 / 2 / 0.5 | 0.71 | 0.401 | 0.243 | 0.692 | 0.000 | 0.771 | 0.000 |

The pick (:func:`choose`) is the target list with the paper reward (0.482 against 0.456,
a difference of the size that 2 seeds do not resolve) and no COLREG weights (the weighted
configuration fell below ``MIN_SUCCESS``), so ``colreg_study.py`` would train its
paper-reward pieces with the target list and refuse COLREG-reward pieces.  Stand-on
compliance stayed 0.0 even with the encounter type observed: ``colreg_standon.py`` on the
weighted run found all 22 ``colreg_crossing_val`` stand-on encounters "course not held",
entered at step 1 (99 m) and left 2 steps later, own ship slowing from 2.0 to 0.14 m/s by
step 40; over all 50 episodes of that suite its median heading change from the start was
0.6, 3.5, 8.7, 22 and 62 deg at steps 1, 2, 3, 5, 10 (the paper-reward run with the list:
0.8, 2.7, 3.9, 5.9, 10.5): it turns away at once in every crossing, not a weave.  Next: a
term on speed (the stand-on checks judge it; no term rewards it), single-encounter
``colreg_crossing`` first as a curriculum, and LSTM-PPO.

Since then (2026-12-18, later) ``colreg_stand_on`` also judges speed and saturates at
``env.reward.stand_on_cap`` tolerances (default 1, the earlier form); the weighted rows
above ran before the speed part existed.  On ``colreg_crossing`` alone (COLREG_STUDY.md, "A term
on speed"), a cap of 12 held PPO's heading 22 steps after entry instead of 2, which the
configuration ``ais_encounter_p1_s0.25cap12_c0`` tries on ``colreg_mixed``.  ``--configs
ais_encounter_p1_s0.25cap12_c0`` (2-core Intel Xeon, 16 min beside another run):

| weights port / stand-on (cap) / cpa | success | compliance | head-on | give-way | stand-on | overtaking | overtaken |
|---|---|---|---|---|---|---|---|
| 1 / 0.25 (12) / 0, target list | 0.97 | 0.587 | 0.950 | 0.893 | 0.000 | 0.914 | 0.000 |

the pick (weights included); stand-on and overtaken encounters are still all "course not
held" (51 and 34).  The same configuration with own ship steering only
(``env.rudder_only=true``; ``--configs ais_encounter_p1_s0.25cap12_c0_rudder``, 2-core Intel
Xeon, beside another run):

| weights port / stand-on (cap) / cpa | success | compliance | head-on | give-way | stand-on | overtaking | overtaken |
|---|---|---|---|---|---|---|---|
| 1 / 0.25 (12) / 0, target list, rudder only | 0.70 | 0.484 | 0.667 | 0.706 | 0.020 | 0.719 | 0.029 |

below ``MIN_SUCCESS`` (collisions 0.30), so the pick stands.

With the compliance verdict as a reward (``colreg_verdict``, +-1 per encounter as it
ends; COLREG_STUDY.md "The verdict as a reward"), ``--configs ais_encounter_p1_s0.25cap12_c0_v30``
(2026-12-18, 2-core AMD EPYC, 9 min alone):

| port, stand-on (cap), cpa, verdict | success | compliance | head-on | give-way | stand-on | overtake | overtaken |
|---|---|---|---|---|---|---|---|
| 1 / 0.25 (12) / 0 / 30, target list | 0.95 | 0.593 | 1.000 | 0.823 | 0.000 | 0.957 | 0.000 |

the new pick.  Rows from other machines and commits are not reruns of each other: the
previous pick's configuration, run on the same AMD machine and the current code with
``usv-jax train`` (same seeds), gave success 0.85 and compliance 0.514 against its row's
0.97 and 0.587, and exactly the same on that row's commit (83b817b) on the AMD machine:
the difference is the machine's rounding, not the code (COLREG_STUDY.md).

    python experiments/colreg_tune.py --out runs/colreg_tune [--algos ppo,lstm_ppo]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys

sys.path.insert(0, os.path.dirname(__file__))
import protocol  # noqa: E402
from colreg_study import RAY_VELOCITY, SCENARIO, env_overrides, reward_overrides  # noqa: E402

from usv_jax.env.reward import COLREG_TERMS  # noqa: E402
from usv_jax.sweep import run_dir, sweep  # noqa: E402
from usv_jax.training.runs import read_json, write_json  # noqa: E402

SUITE = f"{SCENARIO}_val"
SEEDS, SEED, TOTAL_STEPS = 2, 100, 2_000_000
MIN_SUCCESS = 0.85
NONE = dict.fromkeys(COLREG_TERMS, 0.0)


def _weights(port, stand_on, cpa, **shape):
    """The ``env.reward`` overrides of one configuration: the three COLREG weights and any
    other term or shape of the terms (``stand_on_cap``, ``colreg_verdict``)."""
    return {"colreg_port": port, "colreg_stand_on": stand_on, "colreg_cpa": cpa, **shape}


# name -> (env.target_obs, env.reward overrides, other USVEnv options).  The first is the
# baseline a pick must beat.
CONFIGS = {
    "paper": ("none", NONE, {}),
    "p1_s2_c0.5": ("none", _weights(1.0, 2.0, 0.5), {}),
    "ais_encounter_paper": ("ais_encounter", NONE, {}),
    "ais_encounter_p1_s2_c0.5": ("ais_encounter", _weights(1.0, 2.0, 0.5), {}),
    "ais_encounter_p1_s0.25cap12_c0": ("ais_encounter", _weights(1.0, 0.25, 0.0, stand_on_cap=12.0), {}),
    # Own ship steers only, at the speed she starts with (the stand-on checks judge speed,
    # and with the throttle PPO sped up past their tolerance within 20 steps).
    "ais_encounter_p1_s0.25cap12_c0_rudder": (
        "ais_encounter",
        _weights(1.0, 0.25, 0.0, stand_on_cap=12.0),
        {"rudder_only": True},
    ),
    # The same with own heading change since each encounter's entry in the target list (a
    # feed-forward policy cannot otherwise see how far she has drifted from the course
    # Rule 17 asks her to keep).
    "ais_encounter_heading_p1_s0.25cap12_c0_rudder": (
        "ais_encounter_heading",
        _weights(1.0, 0.25, 0.0, stand_on_cap=12.0),
        {"rudder_only": True},
    ),
    # The pick's with the compliance verdict as a reward (+-30 per encounter as it ends):
    # on colreg_crossing it brought give-way compliance to 1.0 (stand-on still 0).
    "ais_encounter_p1_s0.25cap12_c0_v30": (
        "ais_encounter",
        _weights(1.0, 0.25, 0.0, stand_on_cap=12.0, colreg_verdict=30.0),
        {},
    ),
}
BASELINE = "paper"
RESULTS = os.path.join(os.path.dirname(__file__), "results", "colreg")
KEPT = ("config.json", "summary.json", "eval.json")


def train(args, algo: str, name: str) -> str:
    target_obs, weights, env = CONFIGS[name]
    out = os.path.join(args.out, algo, name)
    cfg = protocol.sweep_config(
        algos=(algo,),
        scenarios=(SCENARIO,),
        seeds=SEEDS,
        total_steps=TOTAL_STEPS,
        seed=SEED,
        overrides=protocol.study_overrides((algo,))
        + RAY_VELOCITY
        + (f"env.target_obs={target_obs}",)
        + reward_overrides(weights)
        + env_overrides(env)
        + (f"eval_suite={SUITE}",),
    )
    sweep(cfg, out, verbose=not args.quiet, report=False)
    return run_dir(out, SCENARIO, algo)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/colreg_tune")
    ap.add_argument("--algos", default="ppo,lstm_ppo")
    ap.add_argument(
        "--configs",
        default=",".join(CONFIGS),
        help=f"names of CONFIGS to train ({BASELINE!r} always: a pick must beat it; others are read if found)",
    )
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    wanted = set(args.configs.split(","))
    unknown = sorted(wanted - set(CONFIGS))
    wanted.add(BASELINE)  # without its row every configuration would "beat" a compliance of 0
    if unknown:
        ap.error(f"--configs {','.join(unknown)} unknown: choose from {','.join(CONFIGS)}")
    rows = []
    for algo in args.algos.split(","):
        for name, (target_obs, weights, env) in CONFIGS.items():
            dest = os.path.join(RESULTS, "tuning", algo, name)
            if not os.path.exists(os.path.join(dest, "eval.json")):
                if name not in wanted:
                    continue
                src = train(args, algo, name)
                os.makedirs(dest, exist_ok=True)
                for f in KEPT:
                    shutil.copy2(os.path.join(src, f), os.path.join(dest, f))
            ev = read_json(os.path.join(dest, "eval.json"))
            rows.append(
                {
                    "algo": algo,
                    "name": name,
                    "target_obs": target_obs,
                    "weights": weights,
                    "env": env,
                    **{k: ev[k] for k in ("success_rate", "compliance_rate", "near_miss_rate", "collision_rate")},
                    **{k: ev[k] for k in ev if k.startswith("compliance_")},
                    "violations": ev.get("violations"),
                }
            )
            print(json.dumps(rows[-1]))
    pick = choose(rows)
    write_json(
        os.path.join(RESULTS, "tuning.json"), {"suite": SUITE, "min_success": MIN_SUCCESS, "rows": rows, "pick": pick}
    )
    print("pick:", "none (nothing beat the baseline's compliance)" if pick is None else pick)


def choose(rows: list):
    """The study's traffic settings from the tuning rows: the observation (``target_obs``),
    the other env options (``env``) and COLREG weights of the most compliant configuration
    with validation success at least ``MIN_SUCCESS`` whose compliance beats its
    algorithm's :data:`BASELINE` (the paper reward without a target list).  If that
    configuration is the paper reward, the weights are those of the most compliant
    weighted one with the same observation and options that reaches ``MIN_SUCCESS`` (None
    if none does).  None if nothing beats the baseline."""
    good = lambda r: r["success_rate"] >= MIN_SUCCESS
    weighted = lambda r: any(r["weights"].get(k) for k in COLREG_TERMS)
    best = None
    for algo in sorted({r["algo"] for r in rows}):
        mine = [r for r in rows if r["algo"] == algo]
        base = next((r["compliance_rate"] for r in mine if r["name"] == BASELINE), 0.0)
        ok = [r for r in mine if good(r) and r["compliance_rate"] > base]
        top = max(ok, key=lambda r: (r["compliance_rate"], r["success_rate"]), default=None)
        if top is not None and (best is None or top["compliance_rate"] > best["compliance_rate"]):
            best = top
    if best is None:
        return None
    same_obs = [
        r
        for r in rows
        if r["algo"] == best["algo"] and r["target_obs"] == best["target_obs"] and r["env"] == best["env"]
    ]
    weights = (
        best
        if weighted(best)
        else max(filter(good, filter(weighted, same_obs)), key=lambda r: r["compliance_rate"], default=None)
    )
    return {
        "algo": best["algo"],
        "name": best["name"],
        "target_obs": best["target_obs"],
        "weights": None if weights is None else weights["weights"],
        "weights_from": None if weights is None else weights["name"],
        "env": best["env"],
        "compliance_rate": best["compliance_rate"],
        "success_rate": best["success_rate"],
    }


if __name__ == "__main__":
    main()
