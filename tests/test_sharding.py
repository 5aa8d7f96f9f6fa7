"""Sharded training on 2 forced CPU devices gives the parameters of a one-device run."""

import os
import subprocess
import sys

HELPER = os.path.join(os.path.dirname(__file__), "helpers", "sharded_training.py")


def test_seed_and_boat_sharding_match_one_device(tmp_path):
    r = subprocess.run([sys.executable, HELPER, str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    assert "laid out over 2 devices by seed" in r.stdout
    assert "laid out over 2 devices by boat" in r.stdout
    assert "SHARDED-OK" in r.stdout
