#!/usr/bin/env python
"""Why a scripted COLREG pilot's encounters on the validation suites were not compliant:
its compliance per encounter type and the first failed check of each violation
(``evaluation.summarise``'s ``violations``), per suite.  Validation suites only.

    python experiments/colreg_violations.py                 # the tuned planner
    python experiments/colreg_violations.py --pilot colreg_pilot_rule17

Result (2026-12-22, 2-core AMD EPYC, 5 min; the third tuning round's planner): of 48
violations, 23 + 11 stand-on and 13 overtaken ``course_not_held``, and one head-on
``port_swing``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(__file__))
import colreg_pilot_tune  # noqa: E402
import colreg_study  # noqa: E402

from usv_jax import evaluation  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--pilot", default=colreg_study.PLANNER, help="a colreg_study scripted pilot (default: the planner)"
    )
    ap.add_argument("--episodes", type=int, default=50, help="scenarios per suite")
    args = ap.parse_args()
    extra = colreg_study.HEADING_OBS if args.pilot == colreg_study.PLANNER else ()
    for suite in colreg_pilot_tune.SUITES:
        env, params = colreg_study.pilot_eval_env(suite, extra)
        pilot = colreg_study.scripted_pilot(args.pilot, env, params)
        (episodes,) = evaluation.evaluate_params(pilot, {"unused": jnp.zeros(1)}, env, params, args.episodes)
        m = evaluation.summarise(episodes)
        shown = {k: round(v, 3) for k, v in m.items() if k.startswith("compliance")}
        print(suite, json.dumps(shown), json.dumps({k: v for k, v in m["violations"].items() if v}), flush=True)


if __name__ == "__main__":
    main()
