"""Learning is pinned: every preset's parameters after 3 updates on a tiny setup equal the
ones recorded in tests/data/reference_params.npz (recorded before the agents were split
into one file per algorithm; see tests/helpers/reference_learning.py)."""

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "helpers"))
import reference_learning as R  # noqa: E402


# LSTM-PPO shares PPO's update and the LSTM has its own equivalence tests, so its
# recorded parameters are checked in the slow run only (about 1 min on 2 cores).
@pytest.mark.parametrize(
    "algo", [pytest.param(a, marks=pytest.mark.slow) if a == "lstm_ppo" else a for a in R.SETTINGS]
)
def test_parameters_after_three_updates_equal_the_recorded_ones(algo):
    ref = np.load(R.PATH)
    got = R.flat_params(algo)
    assert sorted(got) == sorted(k for k in ref.files if k.startswith(algo + "/"))
    for k, v in got.items():
        # Float reassociation (another CPU, a reordered mean) moves parameters by ~1e-6;
        # the updates themselves move them by 2e-3 to 7e-3 (measured when recorded).
        np.testing.assert_allclose(v, ref[k], rtol=1e-4, atol=2e-5, err_msg=k)
