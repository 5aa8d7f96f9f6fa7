"""Fault injection: runs killed at random points (also while a checkpoint is being written)
or interrupted with Ctrl-C resume to exactly the uninterrupted result, and damaged run
files give one clear line without touching the other files."""

import csv
import hashlib
import os
import random
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "helpers"))
from tiny_runs import fault_config  # noqa: E402

from usv_jax.cli import main  # noqa: E402
from usv_jax.runner import train  # noqa: E402
from usv_jax.training.runs import load_run  # noqa: E402

HELPER = os.path.join(os.path.dirname(__file__), "helpers", "faulty_run.py")
# One worker runs this module (pytest-xdist --dist loadgroup): the reference run is trained
# once, not once per worker (about 40 s each on a 2-core machine).
pytestmark = pytest.mark.xdist_group("faults_reference")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("faults") / "uninterrupted")
    train(fault_config(), out, verbose=False, plots=False)
    return out


def _helper(out, *args, timeout=300):
    return subprocess.run([sys.executable, HELPER, out, *args], capture_output=True, text=True, timeout=timeout)


def _rows(path):
    """CSV rows without the wall-clock column (the only one that may differ)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    drop = rows[0].index("wall_s")
    return [[v for i, v in enumerate(r) if i != drop] for r in rows]


def assert_same_run(a, b):
    for name in ("metrics.csv", "eval_curve.csv"):
        assert _rows(os.path.join(a, name)) == _rows(os.path.join(b, name)), name
    (_, _, sa), (_, _, sb) = load_run(a), load_run(b)
    for x, y in zip(jax.tree.leaves(sa), jax.tree.leaves(sb)):
        if jax.numpy.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert os.path.exists(os.path.join(b, "summary.json")) and os.path.exists(os.path.join(b, "eval.json"))


def test_killed_while_writing_a_checkpoint_resumes_to_the_same_run(reference, tmp_path):
    """SIGKILL a few milliseconds into the 3rd checkpoint write, resume; then, as if killed
    after the final checkpoint but before summary.json, resume again: it only summarises."""
    out = str(tmp_path / "killed")
    r = _helper(out, "--kill-in-save", "3", f"{random.Random(0).uniform(0.0, 0.02):.4f}")
    assert r.returncode == -signal.SIGKILL, r.stdout + r.stderr
    r = _helper(out, "--resume")
    assert r.returncode == 0 and "FINISHED" in r.stdout, r.stdout + r.stderr
    assert_same_run(reference, out)
    os.remove(os.path.join(out, "summary.json"))
    assert train(None, out, resume=True, verbose=False, plots=False) is not None
    assert_same_run(reference, out)


@pytest.mark.slow
@pytest.mark.parametrize("trial", range(3))
def test_killed_twice_while_writing_checkpoints_resumes_to_the_same_run(reference, tmp_path, trial):
    out = str(tmp_path / "killed")
    rng = random.Random(100 + trial)
    for n in (rng.randint(1, 4), rng.randint(1, 4)):
        r = _helper(
            out,
            *(["--resume"] if os.path.exists(out) else []),
            "--kill-in-save",
            str(n),
            f"{rng.uniform(0.0, 0.05):.4f}",
        )
        assert r.returncode == -signal.SIGKILL, r.stdout + r.stderr
    r = _helper(out, "--resume")
    assert r.returncode == 0 and "FINISHED" in r.stdout, r.stdout + r.stderr
    assert_same_run(reference, out)


@pytest.mark.slow
@pytest.mark.parametrize("trial", range(4))
def test_killed_at_random_times_resumes_to_the_same_run(reference, tmp_path, trial):
    out = str(tmp_path / "killed")
    rng = random.Random(trial)
    for _ in range(2):
        p = subprocess.Popen(
            [sys.executable, HELPER, out, *(["--resume"] if os.path.exists(out) else [])],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        time.sleep(rng.uniform(5.0, 20.0))
        p.kill()
        p.communicate()
    r = _helper(out, "--resume")
    assert r.returncode == 0 and "FINISHED" in r.stdout, r.stdout + r.stderr
    assert_same_run(reference, out)


@pytest.mark.slow
def test_ctrl_c_at_any_time_stops_after_the_chunk_with_a_checkpoint_and_resumes(reference, tmp_path):
    out = str(tmp_path / "interrupted")
    p = subprocess.Popen([sys.executable, HELPER, out], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 240
    while not os.path.exists(os.path.join(out, "metrics.csv")) and time.time() < deadline:
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=240)
    assert p.returncode == 0 and "STOPPED" in stdout, stdout + stderr
    assert not os.path.exists(os.path.join(out, "summary.json"))
    r = _helper(out, "--resume")
    assert r.returncode == 0 and "FINISHED" in r.stdout, r.stdout + r.stderr
    assert_same_run(reference, out)


def test_ctrl_c_during_a_checkpoint_write_is_not_lost(reference, tmp_path):
    """SIGINT a few milliseconds into the 2nd checkpoint write: the write completes, the run
    stops at that chunk, and the resumed run is the uninterrupted one."""
    out = str(tmp_path / "interrupted")
    r = _helper(out, "--sigint-in-save", "2", "0.005")
    assert r.returncode == 0 and "STOPPED" in r.stdout, r.stdout + r.stderr
    assert "update     2/8" in r.stdout and "update     3/8" not in r.stdout, r.stdout
    r = _helper(out, "--resume")
    assert r.returncode == 0 and "FINISHED" in r.stdout, r.stdout + r.stderr
    assert_same_run(reference, out)


def _digests(run_dir):
    out = {}
    for dirpath, _, files in os.walk(run_dir):
        for f in files:
            path = os.path.join(dirpath, f)
            out[os.path.relpath(path, run_dir)] = hashlib.sha256(open(path, "rb").read()).hexdigest()
    return out


def _damage(path, how):
    data = open(path, "rb").read()
    with open(path, "wb") as f:
        f.write(data[: len(data) // 2] + b"\x00garbage" if how == "truncate" else b"{not json")


def _latest_checkpoint_file(run_dir):
    ckpt = os.path.join(run_dir, "checkpoints")
    latest = max((d for d in os.listdir(ckpt) if d.isdigit()), key=int)
    files = [os.path.join(dp, f) for dp, _, fs in os.walk(os.path.join(ckpt, latest)) for f in fs]
    return max(files, key=os.path.getsize)


@pytest.mark.parametrize("victim", ["config.json", "metrics.csv", "eval_curve.csv", "checkpoint"])
def test_a_damaged_run_file_gives_one_line_and_touches_nothing_else(reference, tmp_path, capsys, victim):
    import shutil

    out = str(tmp_path / "run")
    shutil.copytree(reference, out)
    os.remove(os.path.join(out, "summary.json"))  # so that --resume has work to do
    path = _latest_checkpoint_file(out) if victim == "checkpoint" else os.path.join(out, victim)
    _damage(path, "json" if victim == "config.json" else "truncate")
    before = _digests(out)
    command = ["train", "--resume", "--out", out, "--quiet"]
    assert main(command) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("usv-jax: error:"), err
    assert (victim if victim != "checkpoint" else "checkpoint") in err[0]
    assert _digests(out) == before  # nothing written, nothing lost
    if victim in ("config.json", "checkpoint"):
        assert main(["eval", out]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
