#!/usr/bin/env bash
# The comparison study: 4 algorithms x 2 scenarios x 10 seeds, then the report; the study's
# budget, schedules and evaluation points are in experiments/protocol.py, the tuned
# settings in experiments/results/tuning.json (picked on validation scenarios by
# experiments/tune.py). Restartable, also on another machine: rerun the same command;
# finished (scenario, algorithm) pieces are kept in experiments/results/study/ (in the repo),
# with the table and figures, from which `usv-jax report experiments/results/study` redraws
# everything. SCENARIOS=paper_simple (or ALGOS=sac) runs a part of the study.
set -euo pipefail
OUT=${OUT:-runs/table1}
python "$(dirname "$0")"/table1.py --out "$OUT" ${SCENARIOS:+--scenarios "$SCENARIOS"} ${ALGOS:+--algos "$ALGOS"}
