"""Run by tests/test_faults.py in a fresh process: train (or resume) a tiny run, and
optionally kill this process with SIGKILL while its Nth checkpoint is being written.

    python faulty_run.py OUT_DIR [--resume] [--kill-in-save N DELAY_S] [--sigint-in-save N DELAY_S]
"""

import os
import signal
import sys
import threading

sys.path.insert(0, os.path.dirname(__file__))
from tiny_runs import fault_config  # noqa: E402

from usv_jax.runner import train  # noqa: E402
from usv_jax.training import checkpoint  # noqa: E402


def signal_during_save(n: int, delay: float, sig):
    """Send ``sig`` to this process ``delay`` seconds into its ``n``-th checkpoint write."""
    original, calls = checkpoint.Checkpointer.save, [0]

    def save(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] == n:
            threading.Timer(delay, os.kill, (os.getpid(), sig)).start()
        return original(self, *args, **kwargs)

    checkpoint.Checkpointer.save = save


if __name__ == "__main__":
    # As at a terminal: a process started from a background job (`cmd &` in a script, as a
    # detached test run is) inherits SIGINT ignored, and then no Ctrl-C reaches the loop.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    out, argv = sys.argv[1], sys.argv[2:]
    for flag, sig in (("--kill-in-save", signal.SIGKILL), ("--sigint-in-save", signal.SIGINT)):
        if flag in argv:
            i = argv.index(flag)
            signal_during_save(int(argv[i + 1]), float(argv[i + 2]), sig)
    resume = "--resume" in argv
    result = train(None if resume else fault_config(), out, resume=resume, verbose=True, plots=False)
    print("FINISHED" if result is not None else "STOPPED", flush=True)
