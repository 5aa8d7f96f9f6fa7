"""CLI smoke runs (tiny settings)."""

import json
import os
import subprocess
import sys

import pytest

from usv_jax.cli import main


def test_demo_writes_summary_and_figure(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--boats", "4", "--pool-size", "2", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert 0.0 <= summary["success_rate"] <= 1.0 and summary["boats"] == 4
    assert (out / "demo.png").stat().st_size > 10_000
    assert "success_rate" in capsys.readouterr().out


def test_bench_env_prints_table_and_json(tmp_path, capsys):
    path = tmp_path / "bench.json"
    assert (
        main(
            [
                "bench",
                "env",
                "--scenario",
                "open_water",
                "--boats",
                "1,2",
                "--steps",
                "2",
                "--repeats",
                "1",
                "--seconds",
                "0",
                "--json",
                str(path),
            ]
        )
        == 0
    )
    rows = json.loads(path.read_text())["rows"]
    assert [r["boats"] for r in rows] == [1, 2] and all(r["boat_steps_per_s"] > 0 for r in rows)
    assert "boat-steps/s" in capsys.readouterr().out


def test_bench_train_prints_rates_and_flop_bounds(tmp_path, capsys):
    path = tmp_path / "train.json"
    argv = ["bench", "train", "--algos", "a2c", "--boats", "4", "--updates", "1", "--seconds", "0", "--repeats", "2"]
    assert main([*argv, "--set", "env.n_rays=8", "--ceiling", "--json", str(path)]) == 0
    (row,) = json.loads(path.read_text())["rows"]
    assert len(row["env_steps_per_s_windows"]) == 2 and row["env_steps_per_s"] > 0
    f = row["flops_per_env_step"]
    assert 0 < f["matmul"] <= f["total"] <= f["total_upper"]
    # The ceiling is timed in windows beside the training's, one fraction per pair.
    frac = row["fraction_of_matmul_ceiling"]
    assert len(frac["windows"]) == len(frac["matmul_gflops_windows"]) == 2
    assert 0 < frac["min"] <= frac["median"] <= frac["max"]
    gflops = [w * f["total"] / 1e9 for w in row["env_steps_per_s_windows"]]
    assert frac["windows"] == pytest.approx([g / c for g, c in zip(gflops, frac["matmul_gflops_windows"])])
    out = capsys.readouterr().out
    assert "MFLOP/step" in out and "in the windows beside it" in out


def test_maneuver_prints_json(capsys):
    assert main(["maneuver", "--preset", "small_usv", "--zigzag", "10"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["turning_circle"]["tactical_diameter_over_L"] > 1.0 and "zigzag_10" in out


def test_bad_value_gives_clear_error_and_exit_code(capsys):
    assert main(["demo", "--scenario", "nowhere", "--boats", "1"]) == 2
    assert "scenario='nowhere'" in capsys.readouterr().err


def test_incomplete_distributed_flags_give_one_line_and_exit_code_2(capsys, tmp_path):
    assert main(["train", "--out", str(tmp_path / "r"), "--coordinator", "127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert "give all three or none" in err and len(err.strip().splitlines()) == 1
    flags = ["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "2"]
    assert main(["train", "--out", str(tmp_path / "r"), *flags]) == 2
    assert "--process-id=2 is invalid" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "r")


def test_console_script_entry_point():
    r = subprocess.run([sys.executable, "-m", "usv_jax.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "demo" in r.stdout
