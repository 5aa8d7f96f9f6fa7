#!/usr/bin/env bash
# The Table-1 study: 4 algorithms x 2 scenarios x 10 seeds, then the report; the study's
# budget, schedules and evaluation points are in experiments/protocol.py, the tuned
# settings in experiments/results/tuning.json (picked on validation scenarios by
# experiments/tune.py). Restartable: rerun the same command after an interruption;
# SCENARIOS=paper_simple runs one scenario (a piece of the study) at a time.
# Then copies the table, the figures and the raw per-run data into experiments/results/table1/,
# from which `usv-jax report experiments/results/table1` redraws everything.
set -euo pipefail
OUT=${OUT:-runs/table1}
python "$(dirname "$0")"/table1.py --out "$OUT" ${SCENARIOS:+--scenarios "$SCENARIOS"}
DEST=experiments/results/table1
mkdir -p "$DEST"
cp "$OUT"/sweep.json "$OUT"/table1.md "$OUT"/table1.csv "$OUT"/table1.json "$OUT"/fig*.png "$DEST"/
for run in "$OUT"/*/*/; do
  rel=${run#"$OUT"/}
  mkdir -p "$DEST/$rel"
  cp "$run"/config.json "$run"/summary.json "$run"/eval.json "$run"/eval_curve.csv "$run"/metrics.csv \
     "$run"/eval_tracks.npz "$DEST/$rel"
done
# Training-progress tracks (Fig. 15) of LSTM-PPO on paper_simple.
cp -r "$OUT"/paper_simple/lstm_ppo/eval_history "$DEST"/paper_simple/lstm_ppo/
