#!/usr/bin/env python
"""Does the size of the training pool slow training?  One process, the sides alternating.

The traffic study's LSTM-PPO pieces train on 64, 512 or 2,048 scenarios of
``colreg_converging`` (``env.pool_size``).  Their ``summary.json`` speeds differ by 2x, but
they ran on different machines of one name, and those differ by 3x on one setting.  Here
every pool size is built in one process and timed in alternating windows
(:func:`usv_jax.bench.timed_windows`: at least ``--seconds`` per window, ``--repeats``
windows, median and range, compile apart) for:

- ``env``: the full env step with auto-reset under random actions (:func:`usv_jax.bench.env_side`),
  256 boats, the study's env options (ray velocities, the target list with Rule 17(b)'s switch);
- ``train``: ``--updates`` whole updates of the study's LSTM-PPO setting
  (``colreg_kickstart_held_converging_extremis_sow``: the imitation of the stand-on-first
  pilot, 8 epochs of 8 minibatches) with the update's metrics kept as an output, as the
  host loop keeps them (so that XLA cannot drop work that only the metrics need).

    python experiments/bench_pool.py --pools 64,2048 --seconds 5 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))

import colreg_study  # noqa: E402

from usv_jax import bench, machine  # noqa: E402

SETTING = "colreg_kickstart_held_converging_extremis_sow"
SCENARIO = colreg_study.train_scenario(SETTING)


def study_sets(pool: int) -> list:
    """The study's overrides of the LSTM-PPO piece of :data:`SETTING`, with ``pool`` scenarios."""
    return [*colreg_study.piece_overrides(SETTING, "lstm_ppo"), f"env.pool_size={pool}", f"env.scenario={SCENARIO}"]


def train_side(pool: int, updates: int) -> bench.Side:
    """``updates`` updates of the piece's config at ``pool`` scenarios, its metrics kept."""
    return bench.train_side("lstm_ppo", 256, SCENARIO, updates, study_sets(pool), keep_metrics=True)[0]


def env_side(pool: int) -> bench.Side:
    from usv_jax.training import config as C

    cfg = C.apply_overrides(C.preset("lstm_ppo"), study_sets(pool))
    env, params = cfg.env.make()
    return bench.env_side(env, params, 256)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pools", default="64,2048", help="comma-separated pool sizes")
    ap.add_argument("--updates", type=int, default=2, help="updates per timed call")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=None, help="write the figures to this JSON file")
    args = ap.parse_args()
    pools = [int(p) for p in args.pools.split(",")]
    report = {"machine": machine.info(), "rows": {}}
    print(machine.describe(report["machine"]))
    for kind, make in (("env", env_side), ("train", lambda p: train_side(p, args.updates))):
        sides = {p: make(p) for p in pools}
        windows = bench.timed_windows(sides, args.seconds, args.repeats)
        for p in pools:
            r = windows[p]
            unit = "boat-steps/s" if kind == "env" else "env steps/s"
            print(f"{kind:5s} pool {p:5d}: {bench.fmt_rate(r['median'], r['min'], r['max'])} {unit}")
            report["rows"][f"{kind}_{p}"] = {**r, "compile_s": sides[p].compile_s, "unit": unit}
    if args.out:
        with open(args.out, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
