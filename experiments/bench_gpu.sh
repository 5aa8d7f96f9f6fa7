#!/usr/bin/env bash
# Env and training benchmarks for a machine with a GPU (JAX with CUDA installed); about
# 4-5 minutes on one H100. Writes JSON next to the CPU results:
#   OUT=experiments/results experiments/bench_gpu.sh
# GPU sizes go higher than the CPU tables: a GPU needs far more boats to fill.
set -euo pipefail
OUT=${OUT:-experiments/results}
mkdir -p "$OUT"
python -c "import jax; print(jax.__version__, jax.devices())"
usv-jax bench env --scenario paper_complex --boats 1024,4096,16384,65536 --steps 50 --repeats 3 \
  --json "$OUT/bench_env_gpu.json"
usv-jax bench train --algos lstm_ppo,ppo,a2c,sac --boats 4096,16384 --updates 2 \
  --json "$OUT/bench_train_gpu.json"
