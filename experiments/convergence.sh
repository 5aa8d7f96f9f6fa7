#!/usr/bin/env bash
# LSTM-PPO convergence runs behind the README's convergence table (one seed each).
# Environment steps and wall seconds to a held-out success of 90% that then holds are in
# runs/conv_*/summary.json under "convergence_90".
set -euo pipefail
# The preset (256 boats) as in the Quickstart, evaluated every 2 chunks of 65,536 env steps.
usv-jax train --algo lstm_ppo --scenario paper_simple --total-steps 2.5e6 --out runs/conv_simple
# paper_complex on 512 training layouts (on the default 64 the held-out success did not
# hold 90%), as measured: with the preset's earlier 1024 boats and 5-update chunks.
usv-jax train --algo lstm_ppo --scenario paper_complex --total-steps 8e6 --log-every 5 --eval-every 2 \
    --set env.pool_size=512 agent.num_boats=1024 --out runs/conv_complex_pool512
