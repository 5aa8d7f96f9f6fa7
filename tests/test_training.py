"""Host loop, checkpoints and exact resume, configs, evaluation and the train/eval/plot CLI."""

import json
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from usv_jax.cli import main
from usv_jax.evaluation import convergence
from usv_jax.runner import train
from usv_jax.training import config as C
from usv_jax.training.callbacks import Callback
from usv_jax.training.checkpoint import Checkpointer
from usv_jax.training.runs import load_run

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "helpers"))
from tiny_runs import tiny_lstm_config  # noqa: E402


class StopAfter(Callback):
    """Asks the run to stop after ``n`` chunks of this call, as Ctrl-C would."""

    def __init__(self, n):
        self.n, self.seen = n, 0

    def on_chunk(self, run, chunk):
        self.seen += 1
        if self.seen >= self.n:
            run.request_stop()


def tiny_config(**changes):
    return tiny_lstm_config(6, 40, agent_changes={"rnd_weight": 0.1}, log_every=2, eval_every=1, **changes)


# The tests of the one full run share a worker (pytest-xdist --dist loadgroup), so that
# the run is trained once, not once per worker.
FULL_RUN_GROUP = pytest.mark.xdist_group("training_full_run")


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("runs") / "full")
    summary = train(tiny_config(keep_policies=True), out, verbose=False)
    return out, summary


@FULL_RUN_GROUP
def test_run_directory_holds_metrics_checkpoint_summary_and_plots(full_run):
    out, summary = full_run
    for name in (
        "config.json",
        "metrics.csv",
        "eval_curve.csv",
        "summary.json",
        "eval.json",
        "eval_episodes.csv",
        "learning_curves.png",
        "eval_trajectories.png",
    ):
        assert os.path.exists(os.path.join(out, name)), name
    assert os.listdir(os.path.join(out, "checkpoints"))
    with open(os.path.join(out, "summary.json")) as f:
        saved = json.load(f)
    assert saved["env_steps_per_seed"] == 8 * 8 * 6 and saved["seeds"] == 2
    for k in ("final_return", "success_rate", "wall_s", "eval_success_rate"):
        assert k in saved
    with open(os.path.join(out, "metrics.csv")) as f:
        rows = f.read().strip().splitlines()
    assert len(rows) == 1 + 3 * 2  # header + 3 chunks x 2 seeds


@FULL_RUN_GROUP
def test_resumed_run_ends_with_identical_parameters(full_run, tmp_path):
    out_full, _ = full_run
    out = str(tmp_path / "resumed")
    assert train(tiny_config(), out, verbose=False, callbacks=[StopAfter(1)]) is None
    assert not os.path.exists(os.path.join(out, "summary.json"))
    with pytest.raises(ValueError, match="resume"):
        train(tiny_config(), out, verbose=False)
    train(None, out, resume=True, verbose=False)
    assert os.path.exists(os.path.join(out, "summary.json"))
    _, _, a = load_run(out_full)
    _, _, b = load_run(out)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    with open(os.path.join(out, "metrics.csv")) as f:
        assert len(f.read().strip().splitlines()) == 1 + 3 * 2


def test_checkpoint_round_trip_keeps_every_leaf(tmp_path):
    state = {
        "w": jnp.arange(6.0).reshape(2, 3),
        "key": jax.random.split(jax.random.key(4), 2),
        "n": jnp.int32(7),
        "nested": {"b": jnp.ones((3,), bool)},
    }
    ck = Checkpointer(str(tmp_path / "ck"))
    ck.save(3, state, {"chunk": 3})
    restored, meta = ck.restore(state)
    assert meta == {"chunk": 3} and ck.latest_step() == 3
    np.testing.assert_array_equal(jax.random.key_data(restored["key"]), jax.random.key_data(state["key"]))
    np.testing.assert_array_equal(restored["w"], state["w"])
    assert restored["nested"]["b"].dtype == jnp.bool_ and int(restored["n"]) == 7


def test_config_round_trip_and_overrides():
    cfg = C.preset("lstm_ppo")
    assert C.from_dict(C.to_dict(cfg)) == cfg
    assert cfg.agent.use_rnd and cfg.agent.network == "lstm" and tuple(cfg.agent.hidden) == (128, 128, 128)
    cfg2 = C.apply_overrides(cfg, ["agent.lr=1e-3", "env.n_rays=90", "agent.use_rnd=false", "seeds=3"])
    assert (cfg2.agent.lr, cfg2.env.n_rays, cfg2.agent.use_rnd, cfg2.seeds) == (1e-3, 90, False, 3)
    with pytest.raises(ValueError, match="agent.lrr"):
        C.apply_overrides(cfg, ["agent.lrr=1"])
    with pytest.raises(ValueError, match="PPOConfig.gamma"):
        C.apply_overrides(cfg, ["agent.gamma=2"])
    with pytest.raises(ValueError, match="TrainConfig.algo"):
        C.TrainConfig(algo="dqn")
    with pytest.raises(ValueError, match="TrainConfig.seeds"):
        C.TrainConfig(seeds=0)
    with pytest.raises(ValueError, match="eval_suite"):
        C.TrainConfig(eval_suite="nowhere")
    with pytest.raises(ValueError, match="TrainConfig.keep_policies='yes' is invalid: must be true or false"):
        C.TrainConfig(keep_policies="yes")
    with pytest.raises(ValueError, match="keep_policies"):
        C.apply_overrides(cfg, ["keep_policies=maybe"])
    for algo in C.ALGOS:
        assert C.preset(algo).agent.total_steps > 0


def test_convergence_needs_the_threshold_to_hold():
    rows = [
        {"seed": 0, "env_steps": s, "wall_s": s / 10, "success_rate": v}
        for s, v in ((1, 0.95), (2, 0.5), (3, 0.92), (4, 0.99))
    ]
    rows.append({"seed": 1, "env_steps": 1, "wall_s": 0.1, "success_rate": 0.2})
    out = convergence(rows)
    assert out[0] == {"env_steps": 3, "wall_s": 0.3} and out[1] is None


def test_cli_train_eval_plot(tmp_path, capsys):
    out = str(tmp_path / "cli")
    rc = main(
        [
            "train",
            "--algo",
            "ppo",
            "--scenario",
            "open_water",
            "--total-steps",
            "1024",
            "--num-boats",
            "16",
            "--log-every",
            "2",
            "--eval-episodes",
            "4",
            "--out",
            out,
            "--quiet",
            "--tensorboard",
            "--set",
            "env.n_rays=8",
            "agent.hidden=[16]",
            "agent.minibatches=2",
        ]
    )
    assert rc == 0
    with open(os.path.join(out, "config.json")) as f:
        saved = json.load(f)
    assert saved["agent"]["num_boats"] == 16 and saved["env"]["n_rays"] == 8
    assert main(["eval", out, "--episodes", "6"]) == 0
    with open(os.path.join(out, "eval.json")) as f:
        ev = json.load(f)
    for k in (
        "success_rate",
        "collision_rate",
        "timeout_rate",
        "path_length_mean",
        "time_to_goal_mean",
        "smoothness",
        "per_seed",
    ):
        assert k in ev
    assert ev["episodes"] == 6
    with open(os.path.join(out, "eval_episodes.csv")) as f:
        assert len(f.read().strip().splitlines()) == 1 + 6
    assert main(["plot", out]) == 0
    assert "learning_curves.png" in capsys.readouterr().out
    # TensorBoard: the metrics.csv columns as scalars, one point per chunk.
    tags = _tensorboard_tags(os.path.join(out, "tensorboard"))
    assert len(tags["train/value_loss"]) == 1024 // (16 * 32 * 2) and "eval/success_rate" in tags
    # The MLP policy exported (no carry) and an episode animated.
    policy_path = str(tmp_path / "mlp.bin")
    assert main(["export", out, "--out", policy_path]) == 0
    assert _policy_actions_match(out, policy_path, seed=0).carry_shapes == []
    gif = str(tmp_path / "ep.gif")
    assert main(["render", out, "--episodes", "2", "--every", "8", "--out", gif]) == 0
    printed = capsys.readouterr().out
    frames = int(printed.split("ep.gif: ")[1].split(" frames")[0])
    from PIL import Image

    with Image.open(gif) as im:  # Pillow merges the repeated end frames of each episode
        assert frames - 2 * 2 <= im.n_frames <= frames and im.size[0] > 200
    assert main(["render", out, "--out", str(tmp_path / "ep.avi")]) == 2
    assert main(["train", "--algo", "ppo", "--out", str(tmp_path / "bad"), "--set", "agent.lr=-1"]) == 2
    assert "PPOConfig.lr" in capsys.readouterr().err
    assert main(["train", "--resume", "--out", str(tmp_path / "nothing")]) == 2
    assert main(["train", "--resume", "--num-boats", "8", "--out", out]) == 2
    assert "only agent.total_steps may change" in capsys.readouterr().err


def _policy_actions_match(run_dir, path, seed, boats=5, steps=6):
    """Actions of the exported policy and of ``algo.act`` on the same observations, the
    carry of each carried across ``steps`` env steps of ``boats`` boats."""
    from usv_jax import policy as P

    exported = P.load(path)
    cfg, algo, state = load_run(run_dir)
    params = jax.tree.map(lambda x: x[seed], algo.params_of(state))
    env, env_params = cfg.env.make()
    obs, env_state = env.reset_batch(jax.random.key(5), boats, env_params)
    carry, carry_x, reset = algo.init_carry(boats), exported.initial_carry(boats), jnp.ones((boats,), bool)
    # Jitted, as everywhere else: stepped op by op, each of the env's few hundred primitives
    # compiles a program of its own (60 of this helper's 63 s on 2 cores).
    act, step = jax.jit(algo.act), jax.jit(env.step_batch)
    for t in range(steps):
        carry, action = act(params, carry, obs, reset)
        action_x, carry_x = exported(np.asarray(obs), carry_x)
        np.testing.assert_allclose(np.asarray(action_x), np.asarray(action), rtol=1e-6, atol=1e-7)
        for a, b in zip(jax.tree.leaves(carry), carry_x):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-6, atol=1e-7)
        obs, env_state, *_ = step(jax.random.key(t), env_state, action, env_params)
        reset = jnp.zeros((boats,), bool)
    return exported


@FULL_RUN_GROUP
def test_exported_lstm_policy_acts_like_the_training_policy(full_run, tmp_path):
    out, _ = full_run
    path = str(tmp_path / "policy.bin")
    assert main(["export", out, "--out", path, "--seed", "1"]) == 0
    exported = _policy_actions_match(out, path, seed=1)
    assert exported.carry_shapes == [(16,), (16,)]  # the LSTM's (c, h) per boat
    # Loading and running it needs jax only: no flax, no training code.
    code = (
        "import sys, numpy as np, usv_jax.policy as P; p = P.load(sys.argv[1]); "
        "a, c = p(np.zeros((3, p.obs_size), np.float32), p.initial_carry(3)); assert a.shape == (3, 2); "
        "bad = [m for m in sys.modules if m.startswith(('flax', 'orbax', 'optax', 'usv_jax.training', "
        "'usv_jax.agents', 'usv_jax.env'))]; assert not bad, bad; print('ok')"
    )
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", code, path], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "ok" in r.stdout, r.stdout + r.stderr
    assert main(["export", out, "--out", path, "--seed", "2"]) == 2


def _tensorboard_tags(directory):
    """Scalar tags in the TensorBoard event files under ``directory`` (TFRecord framing:
    length, its CRC, the Event proto, its CRC)."""
    import struct

    from tensorboardX.proto.event_pb2 import Event

    tags = {}
    for name in os.listdir(directory):
        data = open(os.path.join(directory, name), "rb").read()
        i = 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i : i + 8])
            event = Event.FromString(data[i + 12 : i + 12 + n])
            for v in event.summary.value:
                tags.setdefault(v.tag, []).append((event.step, v.simple_value))
            i += 12 + n + 4
    return tags


def test_run_directories_of_earlier_versions_still_load():
    """Every committed config.json (written before EnvConfig was generated from USVEnv and
    A2C got its own config) loads, and keeps the values it was saved with."""
    import glob

    paths = glob.glob(
        os.path.join(os.path.dirname(__file__), "..", "experiments", "results", "**", "config.json"), recursive=True
    )
    old_format = 0
    for path in paths:
        with open(path) as f:
            saved = json.load(f)
        cfg = C.from_dict(saved)
        assert cfg.algo == saved["algo"] and cfg.agent.lr == saved["agent"]["lr"], path
        assert cfg.agent.num_boats == saved["agent"]["num_boats"] and cfg.env.n_rays == saved["env"]["n_rays"]
        if "max_steps" in saved["env"]:  # the old EnvConfig: EnvParams fields as its own
            old_format += 1
            assert cfg.env.params.get("max_steps", 400) == saved["env"]["max_steps"]
        else:  # today's: EnvParams leaves under env.params, defaults omitted
            assert cfg.env.params == saved["env"].get("params", {}), path
    assert old_format >= 8
    with pytest.raises(ValueError, match="agent.loss"):
        C.from_dict({"algo": "a2c", "agent": {"loss": "ppo"}})


def _strict_json(path):
    def refuse(name):
        raise AssertionError(f"{path} holds {name}, which is not JSON")

    with open(path) as f:
        return json.loads(f.read(), parse_constant=refuse)


@FULL_RUN_GROUP
def test_resume_extends_a_finished_run_and_refuses_other_changes(full_run, tmp_path, capsys):
    import shutil

    out = str(tmp_path / "extended")
    shutil.copytree(full_run[0], out)
    for name in ("summary.json", "eval.json"):  # strict JSON: NaN written as null
        _strict_json(os.path.join(out, name))
    before = _strict_json(os.path.join(out, "summary.json"))
    assert main(["train", "--resume", "--set", "agent.lr=1", "--out", out, "--quiet"]) == 2
    assert "agent.lr" in capsys.readouterr().err
    assert main(["train", "--resume", "--total-steps", "64", "--out", out, "--quiet"]) == 2
    assert "extended, not shortened" in capsys.readouterr().err
    assert main(["train", "--resume", "--total-steps", str(8 * 8 * 8), "--out", out, "--quiet"]) == 0
    after = _strict_json(os.path.join(out, "summary.json"))
    assert (before["updates"], after["updates"]) == (6, 8)
    assert _strict_json(os.path.join(out, "summary_384_steps.json")) == before  # the shorter run's summary kept
    with open(os.path.join(out, "metrics.csv")) as f:
        assert len(f.read().strip().splitlines()) == 1 + 4 * 2  # 3 chunks, then 1 more, x 2 seeds
    with open(os.path.join(out, "eval_curve.csv")) as f:
        assert len(f.read().strip().splitlines()) == 1 + 4 * 2  # no evaluation lost on resume


def test_bad_output_directories_and_values_get_one_line_before_anything_is_written(tmp_path, capsys):
    (tmp_path / "a_file").write_text("keep me too")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    cases = [
        (["--out", str(mine)], "holds no run"),
        (["--out", str(tmp_path / "a_file")], "is a file"),
        (["--set", "agent.lr=abc", "--out", str(tmp_path / "new1")], "agent.lr"),
        (["--set", "agent.hidden=abc", "--out", str(tmp_path / "new2")], "agent.hidden"),
        (["--total-steps", "inf", "--out", str(tmp_path / "new3")], "--total-steps"),
        (["--total-steps", "1e12", "--out", str(tmp_path / "new4")], "2**31"),
        (["--total-steps", "nan", "--out", str(tmp_path / "new5")], "--total-steps"),
        (["--set", "agent.use_rnd=maybe", "--out", str(tmp_path / "new6")], "agent.use_rnd"),
    ]
    for args, words in cases:
        assert main(["train", "--algo", "ppo", *args]) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], (args, err)
    assert (mine / "notes.txt").read_text() == "keep me" and sorted(os.listdir(mine)) == ["notes.txt"]
    assert (tmp_path / "a_file").read_text() == "keep me too"
    assert not any((tmp_path / f"new{i}").exists() for i in range(1, 7))
    assert main(["eval", str(mine)]) == 2 and "not a run directory" in capsys.readouterr().err
    cfg = C.apply_overrides(C.preset("lstm_ppo"), ["agent.use_rnd=False", "agent.clip_value=no", "shard=0"])
    assert (cfg.agent.use_rnd, cfg.agent.clip_value, cfg.shard) == (False, False, False)


@FULL_RUN_GROUP
def test_eval_on_another_suite_writes_beside_the_run_own_result(full_run, capsys):
    out, _ = full_run
    own = open(os.path.join(out, "eval.json")).read()
    assert main(["eval", out, "--suite", "paper_simple", "--episodes", "2"]) == 0
    assert _strict_json(os.path.join(out, "eval_paper_simple.json"))["suite"] == "paper_simple"
    assert open(os.path.join(out, "eval.json")).read() == own


def _host(tree):
    """Arrays of ``tree`` on the host, PRNG keys as their key data (for exact comparison)."""
    as_np = lambda x: np.asarray(jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x)
    return jax.tree.map(as_np, tree)


def test_a_warm_start_loads_the_exported_chunk_untraced_and_computes_the_same(tmp_path):
    from usv_jax.agents.common import run_updates
    from usv_jax.training import loop, program_cache, runs

    cfg = tiny_config()
    _, _, algo = runs.build(cfg)
    state = loop.init_seeds(algo, runs.seed_keys(cfg))
    traces = []

    def chunk(s):
        traces.append(1)  # runs once per trace
        return jax.vmap(lambda x: run_updates(algo, x, 2))(s)

    where = str(tmp_path / "programs")
    plain, how_plain = program_cache.compile_state_step(chunk, state, {"run": 1}, None)
    cold, how_cold = program_cache.compile_state_step(chunk, state, {"run": 1}, where)
    before = len(traces)
    warm, how_warm = program_cache.compile_state_step(chunk, state, {"run": 1}, where)
    assert (how_plain, how_cold, how_warm) == ("traced", "exported", "loaded")
    assert len(traces) == before  # the warm start did not trace
    want = _host(plain(state))
    for got in (cold(state), warm(state)):
        jax.tree.map(np.testing.assert_array_equal, _host(got), want)
    # Another identity is another program; an unreadable file is traced again, with a warning.
    assert program_cache.compile_state_step(chunk, state, {"run": 2}, where)[1] == "exported"
    for name in os.listdir(where):
        with open(os.path.join(where, name), "wb") as f:
            f.write(b"not a program")
    with pytest.warns(UserWarning, match="could not load"):
        _, how = program_cache.compile_state_step(chunk, state, {"run": 1}, where)
    assert how == "exported"


def test_compile_cache_location_follows_the_documented_variables(monkeypatch):
    from usv_jax.training import compile_cache

    monkeypatch.setenv("USV_JAX_CACHE_DIR", "/somewhere/xla")
    assert compile_cache.cache_dir() == "/somewhere/xla"
    monkeypatch.delenv("USV_JAX_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", "/cache-home")
    assert compile_cache.cache_dir() == os.path.join("/cache-home", "usv-jax", "jax")
    monkeypatch.setenv("USV_JAX_CACHE", "0")
    assert compile_cache.cache_dir() is None
    # The suite's own cache (conftest) is what JAX already has: enable() keeps it.
    assert compile_cache.enable() == jax.config.jax_compilation_cache_dir


def test_a_full_disk_gives_one_line(tmp_path, capsys, monkeypatch):
    """Any OSError (a full disk, a read-only directory) ends the command with one line."""
    import errno

    from usv_jax.training import runs

    def full(path, data):
        raise OSError(errno.ENOSPC, "No space left on device", path)

    monkeypatch.setattr(runs, "write_json", full)
    assert main(["train", "--algo", "ppo", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0] and "config.json" in err[0], err


@FULL_RUN_GROUP
def test_kept_policies_hold_every_evaluation_and_reload_to_its_success(full_run):
    """keep_policies: every evaluation's policies, one directory per update of
    eval_curve.csv, each evaluating again to that row's success; the last one is the final
    state's."""
    import csv

    from usv_jax import evaluation

    out, _ = full_run
    with open(os.path.join(out, "eval_curve.csv")) as f:
        rows = list(csv.DictReader(f))
    cfg, algo, updates, load = evaluation.kept_policies(out)
    assert updates == sorted({int(r["update"]) for r in rows}) and len(updates) == 3
    env, env_params = cfg.env.make_eval(cfg.suite)
    evaluate = evaluation.make_evaluator(algo, env, env_params, cfg.eval_episodes)
    for u in updates:
        success = [evaluation.summarise(e)["success_rate"] for e in evaluate(load(u))]
        assert success == [float(r["success_rate"]) for r in rows if int(r["update"]) == u], u
    _, _, state = load_run(out)
    for a, b in zip(jax.tree.leaves(load(updates[-1])), jax.tree.leaves(algo.params_of(state))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(ValueError, match="keep_policies=true"):
        evaluation.kept_policies(os.path.join(os.path.dirname(out), "nothing_kept"))


def test_each_seeds_best_evaluation_is_kept_and_reloads_to_its_success(full_run):
    """best/: per seed, the policy of the evaluation with the highest held-out success (the
    earliest of equals, read off eval_curve.csv), which evaluates again to that success."""
    import csv

    from usv_jax import evaluation

    out, _ = full_run
    with open(os.path.join(out, "eval_curve.csv")) as f:
        rows = list(csv.DictReader(f))
    cfg, algo, params, info = evaluation.best_params(out)
    assert info["suite"] == cfg.suite and len(info["seeds"]) == 2
    for s in (0, 1):
        mine = [r for r in rows if int(r["seed"]) == s]
        top = max(float(r["success_rate"]) for r in mine)
        first = next(r for r in mine if float(r["success_rate"]) == top)
        assert info["seeds"][s]["update"] == int(first["update"]) and info["seeds"][s]["success_rate"] == top
    env, env_params = cfg.env.make_eval(cfg.suite)
    episodes = evaluation.evaluate_params(algo, params, env, env_params, cfg.eval_episodes)
    assert [evaluation.summarise(e)["success_rate"] for e in episodes] == [r["success_rate"] for r in info["seeds"]]
    _, _, state = load_run(out)  # the last iterate: a best kept from earlier is not it
    last = algo.params_of(state)
    for s in (0, 1):
        same = all(
            np.array_equal(np.asarray(a[s]), np.asarray(b[s]))
            for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(last))
        )
        assert same == (info["seeds"][s]["update"] == int(rows[-1]["update"])), (s, info["seeds"][s])
