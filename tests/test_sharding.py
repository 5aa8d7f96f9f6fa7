"""Sharded training on 2 forced CPU devices, and over 2 processes, gives the parameters of a
one-device run."""

import os
import socket
import subprocess
import sys

import jax
import numpy as np
import pytest

HELPER = os.path.join(os.path.dirname(__file__), "helpers", "sharded_training.py")
MULTIHOST = os.path.join(os.path.dirname(__file__), "helpers", "multihost_training.py")


def test_seed_and_boat_sharding_match_one_device(tmp_path):
    r = subprocess.run([sys.executable, HELPER, str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    assert "laid out over 2 devices by seed" in r.stdout
    assert "laid out over 2 devices by boat" in r.stdout
    assert "SHARDED-OK" in r.stdout


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _two_processes(argv_of, timeout=600):
    """Run ``argv_of(process_id, port)`` as processes 0 and 1 of one cluster on loopback."""
    port = _free_port()
    procs = [
        subprocess.Popen(argv_of(i, port), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for i in (1, 0)
    ]
    outs = [p.communicate(timeout=timeout)[0] for p in procs]
    for p, out in zip(procs, outs):
        assert p.returncode == 0, out[-4000:]
    return outs[1], outs[0]  # process 0's output, process 1's


@pytest.mark.slow  # about 1-4 minutes: two interpreters compile the same program on 2 cores
def test_two_processes_train_the_parameters_of_one_and_only_process_0_writes(tmp_path):
    """jax.distributed over 2 local processes (1 CPU device each, so the 2 seeds are laid
    out one per process), with evaluations and checkpoints; then extended by the command
    line in 2 processes, which restores the checkpoint on the same layout."""
    sys.path.insert(0, os.path.dirname(MULTIHOST))
    from tiny_runs import multihost_config

    from usv_jax.runner import train
    from usv_jax.training import config as C
    from usv_jax.training.runs import load_run

    one, multi = str(tmp_path / "one"), str(tmp_path / "multi")
    train(multihost_config(), one, verbose=False, plots=False)
    out0, out1 = _two_processes(lambda i, port: [sys.executable, MULTIHOST, multi, str(i), str(port)])
    assert "laid out over 2 processes, 2 devices by seed" in out0 and "PROCESS-1-DONE" in out1
    assert not os.path.exists(multi + "_follower")  # process 1 was given its own --out: untouched
    assert "update" not in out1  # and it printed no progress of its own

    def same_params():
        for a, b in zip(jax.tree.leaves(load_run(one)[2].params), jax.tree.leaves(load_run(multi)[2].params)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)

    same_params()
    steps = 8 * 8 * 6  # two more updates than the first run's four
    train(
        C.apply_overrides(multihost_config(), [f"agent.total_steps={steps}"]),
        one,
        resume=True,
        verbose=False,
        plots=False,
    )
    flags = ["--resume", "--out", multi, "--total-steps", str(steps), "--num-processes", "2"]
    out0, _ = _two_processes(
        lambda i, port: [
            sys.executable,
            "-m",
            "usv_jax.cli",
            "train",
            *flags,
            "--coordinator",
            f"127.0.0.1:{port}",
            "--process-id",
            str(i),
        ]
    )
    assert "resumed from update 4 of 6" in out0
    same_params()
