"""The benchmark harness itself (never timing: what it counts and how it alternates)."""

import jax
import jax.numpy as jnp

from usv_jax.analysis.flops import jaxpr_flops
from usv_jax.bench import Side, timed_windows


def test_jaxpr_flops_counts_every_scan_iteration_and_the_backward_pass():
    x = jnp.ones((32, 16))
    w = jnp.ones((16, 16))

    def f(x, n):
        return jax.lax.scan(lambda c, _: (jnp.tanh(c @ w), None), x, None, n)[0]

    one = 2 * 32 * 16 * 16
    assert jaxpr_flops(lambda x: f(x, 10), x)["matmul"] == 10 * one
    # XLA's own cost analysis counts the loop body once.
    xla = jax.jit(lambda x: f(x, 10)).lower(x).compile().cost_analysis()
    xla = xla[0] if isinstance(xla, (list, tuple)) else xla
    assert xla["flops"] < 2 * one
    # Backward: the input gradient of each step's matmul (w is closed over, a constant).
    g = jaxpr_flops(jax.grad(lambda x: f(x, 10).sum()), x)
    assert g["matmul"] == 20 * one and g["elementwise"] > 0


def test_jaxpr_flops_counts_the_cheapest_or_the_costliest_branch_of_a_cond():
    x = jnp.ones((8, 8))
    fn = lambda x: jax.lax.cond(x[0, 0] > 0, lambda: x @ x @ x, lambda: x @ x)  # noqa: E731
    assert jaxpr_flops(fn, x)["matmul"] == 2 * 8**3
    assert jaxpr_flops(fn, x, cond="max")["matmul"] == 2 * 2 * 8**3


def test_timed_windows_alternate_sides_and_thread_the_state():
    order = []

    def make(name):
        def step(n):
            order.append(name)
            return n + 1

        return Side(step, 0, units=10.0)

    r = timed_windows({"a": make("a"), "b": make("b")}, seconds=0.0, repeats=3)
    # Warm-up and calibration per side, then one call per window, alternating.
    assert order == ["a", "a", "b", "b", "a", "b", "a", "b", "a", "b"]
    assert r["a"]["calls_per_window"] == 1 and len(r["a"]["rates"]) == 3
    assert r["a"]["min"] <= r["a"]["median"] <= r["a"]["max"]


def test_timed_windows_last_at_least_the_asked_seconds_when_later_calls_run_faster():
    import time

    calls = []

    def step(n):  # the warm-up and calibration calls are slow, every later one fast
        calls.append(n)
        time.sleep(0.2 if len(calls) <= 2 else 0.01)
        return n + 1

    r = timed_windows({"a": Side(step, 0, units=1.0)}, seconds=0.1, repeats=2)["a"]
    assert all(w >= 0.1 for w in r["window_s"]), r["window_s"]
    # The rate counts the calls the window really made (about 1 per 10 ms).
    assert 50 < r["median"] < 110


def test_the_profile_summary_counts_each_op_s_own_time_once(tmp_path, experiment):
    """experiments/profile_update.py: an event's self time is its duration less the events
    nested in it on the same thread; threads are summed, not nested in one another."""
    import gzip
    import json

    profile_update = experiment("profile_update")

    def ev(name, ts, dur, tid=1):
        return {"ph": "X", "name": name, "ts": ts, "dur": dur, "pid": 1, "tid": tid}

    events = [
        ev("while.1", 0, 100),  # holds the two fusions below
        ev("ynn_fusion", 10, 30),
        ev("add_fusion", 50, 20),
        ev("ynn_fusion", 0, 40, tid=2),  # another thread at the same time
        ev("copy.3", 200, 5),
    ]
    (tmp_path / "plugins").mkdir()
    with gzip.open(tmp_path / "plugins" / "t.trace.json.gz", "wt") as f:
        json.dump({"traceEvents": events}, f)
    total, count = profile_update.self_times(str(tmp_path))
    assert total == {"while.1": 50, "ynn_fusion": 70, "add_fusion": 20, "copy.3": 5}
    assert count["ynn_fusion"] == 2
    assert profile_update.group("ynn_fusion.3") == "matmul (YNNPACK fusions, dots)"
    assert profile_update.group("copy_add_fusion") == "other fusions (elementwise)"  # a fusion, not a copy
    assert profile_update.group("copy.3") == "copies, transposes, concatenations"
    assert profile_update.group("$api.py:1 block_until_ready") is None


def test_the_machine_id_names_cpu_family_model_and_vector_extension():
    """Every figure names its CPU; the model name alone ("AMD EPYC") hides CPUs that round
    differently, so the id adds family, model and the widest vector extension."""
    from usv_jax import machine

    zen5 = "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 26\nmodel\t\t: 2\nmodel name\t: AMD EPYC\n"
    zen5 += "flags\t\t: fpu sse2 avx2 avx512f avx512bw\n\nprocessor\t: 1\ncpu family\t: 99\n"
    assert machine.cpu_id(zen5) == "family 26 model 2, AVX-512"
    assert machine.cpu_id("cpu family\t: 23\nmodel\t\t: 49\nflags\t\t: sse2 avx2\n") == "family 23 model 49, AVX2"
    assert machine.cpu_id("") == ""
    m = {"jax": "0.10.2", "cpu": "AMD EPYC", "cpu_count": 2}
    assert machine.describe(m) == "jax 0.10.2, AMD EPYC (2 cores)"  # a file written before cpu_id
    assert machine.describe({**m, "cpu_id": "family 26 model 2, AVX-512"}) == (
        "jax 0.10.2, AMD EPYC, family 26 model 2, AVX-512 (2 cores)"
    )
