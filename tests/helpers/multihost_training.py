"""Run by tests/test_sharding.py as one of two processes on this machine (loopback only):
join a 2-process jax.distributed cluster and train the tiny LSTM-PPO run of
``tiny_runs.multihost_config``; process 0 writes OUT, process 1 is given OUT_follower,
which must stay absent (it writes nothing).

    python multihost_training.py OUT PROCESS_ID PORT
"""

import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
from tiny_runs import multihost_config  # noqa: E402

from usv_jax.training import distributed  # noqa: E402

if __name__ == "__main__":
    out, pid, port = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    distributed.initialize(f"127.0.0.1:{port}", 2, pid)
    from usv_jax.runner import train

    summary = train(multihost_config(), out if pid == 0 else out + "_follower", verbose=True, plots=False)
    print(f"PROCESS-{pid}-DONE", summary["success_rate"], flush=True)
    distributed.shutdown()
