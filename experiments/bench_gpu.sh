#!/usr/bin/env bash
# The speed benchmarks on a machine with a GPU (JAX with CUDA installed), one JSON out:
#   OUT=experiments/results experiments/bench_gpu.sh     -> $OUT/bench_gpu.json
# env step, training throughput with FLOPs and the fraction of the measured matmul ceiling,
# ours against rejax (PPO and SAC; skipped without the [bench] extra) and seconds to 90%
# held-out success (cold and warm compilation cache). Every figure is the median and range of
# 3 windows of >= 5 s. GPU sizes go higher than the CPU tables: a GPU needs far more boats to
# fill. Sized to finish in under 10 minutes; it runs on the CPU too (slowly).
set -euo pipefail
OUT=${OUT:-experiments/results}
BOATS=${BOATS:-16384}
mkdir -p "$OUT"
TMP=$(mktemp -d)
python -c "import jax; print(jax.__version__, jax.devices())"
usv-jax bench env --scenario paper_complex --boats 4096,65536 --json "$TMP/env.json"
usv-jax bench train --algos lstm_ppo,ppo,a2c,sac --boats "$BOATS" --updates 2 --ceiling --json "$TMP/train.json"
python experiments/bench_peers.py --boats "$BOATS" --only ppo,sac --json "$TMP/peers.json" \
  || echo "bench_peers skipped: it needs the [bench] extra (rejax)"
python experiments/bench_solve.py --algos ppo,lstm_ppo --baseline '' --json "$TMP/solve.json"
python - "$TMP" "$OUT/bench_gpu.json" <<'PY'
import json, os, sys
tmp, dest = sys.argv[1:]
out = {k: json.load(open(os.path.join(tmp, f"{k}.json"))) for k in ("env", "train", "peers", "solve")
       if os.path.exists(os.path.join(tmp, f"{k}.json"))}
json.dump(out, open(dest, "w"), indent=2)
print(f"wrote {dest}: {', '.join(out)}")
PY
