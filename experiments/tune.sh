#!/usr/bin/env bash
# Learning-rate tuning behind the Table-1 settings (experiments/table1.sh). Every algorithm
# gets the same grid {3e-4, 1e-3}, 2 seeds, 600k env steps per seed on paper_simple with
# 256 boats per seed, the settings of the study otherwise (SAC with 16-step rollouts).
# The pick per algorithm: highest held-out success IQM, then shortest path, then highest
# final training return. Results: runs/tune/*/table1.md, summarised in
# experiments/results/tuning.md.
set -euo pipefail
for lr in 0.0003 0.001; do
  usv-jax sweep --algos lstm_ppo,ppo,a2c --scenarios paper_simple --seeds 2 --total-steps 6e5 \
    --num-boats 256 --set agent.lr=$lr --out runs/tune/lr_$lr --quiet
  usv-jax sweep --algos sac --scenarios paper_simple --seeds 2 --total-steps 6e5 \
    --num-boats 256 --set agent.lr=$lr agent.rollout_len=16 --out runs/tune/sac_lr_$lr --quiet
done
