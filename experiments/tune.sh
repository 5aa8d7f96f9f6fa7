#!/usr/bin/env bash
# Learning-rate tuning behind the Table-1 budget: every algorithm gets the same grid,
# 2 seeds, 600k env steps per seed on paper_simple (256 boats per seed). Each algorithm's
# best learning rate (highest held-out success IQM, then shortest path) is used by
# experiments/table1.sh. Results: runs/tune/lr_*/table1.md, summarised in
# experiments/results/tuning.md.
set -euo pipefail
for lr in 0.0003 0.001 0.003; do
  usv-jax sweep --algos lstm_ppo,ppo,a2c,sac --scenarios paper_simple --seeds 2 --total-steps 6e5 \
    --num-boats 256 --set agent.lr=$lr --out runs/tune/lr_$lr --quiet
done
