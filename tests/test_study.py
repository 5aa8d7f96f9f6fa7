"""Statistics (IQM, stratified bootstrap, probability of improvement) and the sweep command:
restart skipping, the table files and the figures."""

import json
import os

import numpy as np
import pytest
from scipy import stats as sps

from usv_jax.analysis import stats, study
from usv_jax.cli import main
from usv_jax.sweep import SweepConfig


def test_iqm_matches_scipy_trim_mean():
    rng = np.random.default_rng(0)
    for n in (1, 4, 7, 10, 33):
        x = rng.standard_t(2, size=n)
        assert stats.iqm(x) == pytest.approx(sps.trim_mean(x, 0.25), rel=1e-12)
    assert stats.iqm([1, 2, 3, 4, 5, 6, 7, 100]) == pytest.approx(4.5)
    assert stats.iqm([np.nan, 1.0, 3.0]) == pytest.approx(2.0)  # NaN dropped


def test_bootstrap_interval_of_the_mean_has_the_analytic_width():
    rng = np.random.default_rng(1)
    x = rng.normal(3.0, 2.0, size=400)
    point, lo, hi = stats.stratified_bootstrap(x, stats.mean, reps=4000)
    half = 1.96 * x.std(ddof=1) / np.sqrt(x.size)
    assert point == pytest.approx(x.mean())
    assert lo < point < hi
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.1)


def test_bootstrap_is_stratified_by_task():
    # Pooled, an unstratified resample would move the mix of the two tasks; stratified
    # resampling keeps ten runs of each, so the pooled mean cannot change.
    point, lo, hi = stats.stratified_bootstrap([np.zeros(10), np.ones(10)], stats.mean, reps=500)
    assert point == lo == hi == 0.5


def test_probability_of_improvement():
    assert stats.probability_of_improvement([np.array([2.0, 3.0])], [np.array([0.0, 1.0])])[0] == 1.0
    assert stats.probability_of_improvement([np.ones(5)], [np.ones(5)])[0] == 0.5
    rng = np.random.default_rng(2)
    x, y = rng.normal(0.5, 1, 12), rng.normal(0, 1, 9)
    u = sps.mannwhitneyu(x, y).statistic
    p, lo, hi = stats.probability_of_improvement([x], [y], reps=1000)
    assert p == pytest.approx(u / (x.size * y.size))
    assert lo <= p <= hi
    with pytest.raises(ValueError, match="tasks"):
        stats.probability_of_improvement([x, x], [y])


def test_bad_sweep_settings_name_the_field():
    with pytest.raises(ValueError, match="SweepConfig.algos"):
        SweepConfig(algos=("ppo", "dqn"))
    with pytest.raises(ValueError, match="held-out suite"):
        SweepConfig(scenarios=("two_goals",))
    with pytest.raises(ValueError, match="SweepConfig.seeds"):
        SweepConfig(seeds=0)
    with pytest.raises(ValueError, match="prefix 'td3'"):
        SweepConfig(overrides=("td3:agent.lr=1e-3",))
    with pytest.raises(ValueError, match=r"PPOConfig\.lr=-1"):
        SweepConfig(overrides=("agent.lr=-1",))
    cfg = SweepConfig(overrides=("agent.lr=1e-3", "sac:agent.lr=2e-3"))
    assert cfg.run_config("ppo", "paper_simple").agent.lr == 1e-3
    assert cfg.run_config("sac", "paper_simple").agent.lr == 2e-3


TINY = [
    "--scenarios",
    "open_water",
    "--seeds",
    "2",
    "--total-steps",
    "256",
    "--num-boats",
    "8",
    "--log-every",
    "2",
    "--eval-every",
    "1",
    "--eval-episodes",
    "4",
    "--bootstrap-reps",
    "100",
    "--quiet",
    "--set",
    "env.n_rays=8",
    "env.max_steps=40",
    "agent.hidden=[16]",
    "ppo:agent.minibatches=2",
    "ppo:agent.rollout_len=8",
    "a2c:agent.rollout_len=8",
]


def test_sweep_writes_table_and_figures_and_skips_finished_runs(tmp_path, capsys):
    out = str(tmp_path / "sweep")
    assert main(["sweep", "--algos", "ppo", *TINY, "--out", out]) == 0
    summary = os.path.join(out, "open_water", "ppo", "summary.json")
    mtime = os.path.getmtime(summary)
    assert main(["sweep", "--algos", "ppo", *TINY, "--out", out]) == 0  # restart: nothing left to train
    assert os.path.getmtime(summary) == mtime
    with open(os.path.join(out, "table1.json")) as f:
        table = json.load(f)
    assert {(r["scenario"], r["algo"]) for r in table["rows"]} == {("open_water", "ppo"), ("all", "ppo")}
    row = table["rows"][0]
    with open(os.path.join(out, "open_water", "ppo", "eval.json")) as f:
        per_seed = [s["success_rate"] for s in json.load(f)["per_seed"]]
    assert row["success_rate"]["per_seed"]["open_water"] == per_seed and len(per_seed) == 2
    iqm = row["success_rate"]["iqm"]
    assert iqm["low"] <= iqm["point"] <= iqm["high"]
    for name in ("table1.md", "table1.csv", "fig12_learning_curves.png"):
        assert os.path.getsize(os.path.join(out, name)) > 200, name
    with open(os.path.join(out, "table1.csv")) as f:
        assert len(f.read().strip().splitlines()) == 1 + 2 * len(study.METRICS)  # header + 2 rows x metrics
    # One run: the equal wall-clock budget is its own training time, so success there is
    # its last evaluation's, which evaluated the final policy like eval.json.
    assert table["equal_wall_s"]["open_water"] == json.load(open(summary))["wall_s"]
    assert row["success_at_equal_wall"]["per_seed"]["open_water"] == per_seed
    budget = table["budget"]["open_water/ppo"]
    cfg = json.load(open(os.path.join(out, "open_water", "ppo", "config.json")))
    assert budget["replay_ratio"] == cfg["agent"]["epochs"]
    assert budget["boats_per_seed"] == cfg["agent"]["num_boats"] and budget["flops_per_env_step"] > 0
    assert budget["gradient_steps_per_seed"] % (cfg["agent"]["epochs"] * cfg["agent"]["minibatches"]) == 0
    pl = table["plateau"]["open_water/ppo"]
    assert len(pl["iqm_success"]) == len(pl["env_steps"]) and 0.0 <= pl["last_fifth_range"] <= 1.0
    # Other settings in the same directory are refused rather than mixed in.
    assert main(["sweep", "--algos", "ppo", *TINY, "--seeds", "3", "--out", out]) == 2
    assert "seeds" in capsys.readouterr().err
    assert main(["report", out, "--bootstrap-reps", "100"]) == 0
    capsys.readouterr()
    with open(summary, "w") as f:  # a damaged run file: one line naming it
        f.write('{"algo": "ppo", ')
    assert main(["report", out, "--bootstrap-reps", "100"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "summary.json is not valid JSON" in err[0], err


def test_statistics_agree_with_rliable():
    """IQM and probability of improvement equal rliable's (Agarwal et al. 2021); the
    stratified-bootstrap intervals agree with rliable's to within resampling noise."""
    from rliable import library as rly
    from rliable import metrics

    rng = np.random.default_rng(3)
    x = rng.beta(5, 2, size=(10, 2))  # [runs, tasks], rliable's layout
    y = rng.beta(4, 3, size=(10, 2))
    tasks = lambda m: [m[:, j] for j in range(m.shape[1])]  # noqa: E731
    assert stats.iqm(x) == pytest.approx(metrics.aggregate_iqm(x), abs=1e-12)
    assert stats.probability_of_improvement(tasks(x), tasks(y), reps=10)[0] == pytest.approx(
        metrics.probability_of_improvement(x, y), abs=1e-12
    )
    point, lo, hi = stats.stratified_bootstrap(tasks(x), stats.iqm, reps=2000)
    _, cis = rly.get_interval_estimates({"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=2000)
    assert (lo, hi) == pytest.approx((cis["x"][0, 0], cis["x"][1, 0]), abs=0.02)
    assert lo < point < hi
