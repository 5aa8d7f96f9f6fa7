#!/usr/bin/env bash
# Training throughput table of the README (one seed, compile time apart).
set -euo pipefail
usv-jax bench train --algos lstm_ppo,ppo,a2c,sac --boats 1024,4096 --updates 2 --json experiments/results/bench_train_cpu.json
usv-jax bench train --algos lstm_ppo --boats 1024,4096 --updates 2 --set agent.epochs=1 --json experiments/results/bench_train_cpu_lstm_1epoch.json
