"""Deterministic evaluation of trained policies on held-out scenario suites.

Each episode starts on suite scenario ``i % len(suite)`` (at rest, or under way with traffic:
:class:`~usv_jax.env.USVEnv` ``start_speed``) and runs the policy's
mode (tanh of the mean, no sampling, curiosity off) until it ends or ``max_steps``.
Per episode: success, collision, out of area, timeout, steps, time to goal [s], path
length [m], straight-line distance [m], smoothness = mean |yaw rate| [deg/s] and total
heading change [deg]; with ``record`` also the track (x, y per step, NaN after the end).

:func:`evaluate` reads a run directory (config + latest checkpoint), evaluates every seed
and writes ``eval.json`` (aggregates and per-seed values) and ``eval_episodes.csv`` (for
another suite than the run's own: ``eval_<suite>.json`` ...).  :class:`EvalCallback` is the
same evaluation inside the host loop, every ``eval_every`` chunks: ``eval_curve.csv``,
``eval_history/``, the summary's held-out success and convergence, and each seed's best
policy so far (``best/``: the parameters of the evaluation with the highest held-out
success, the earliest of equals, as SB3's ``EvalCallback`` keeps its best model, since the
last iterate of a run can be far from its best; :func:`best_params` reads them).

With target vessels (the ``colreg_*`` families) ``eval.json`` also carries the COLREG
metrics of :func:`traffic_summary`: near-miss rate, encounters, the share of compliant
encounters (all and per type) and the mean minimum distance to the targets.

Convergence (``summary.json``): the first evaluation at which a seed's held-out success
rate reaches ``threshold`` (0.9) and stays there at every later evaluation, in env steps
(per seed) and wall seconds since the start of training (compile included).
"""

from __future__ import annotations

import concurrent.futures
import csv
import os
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from usv_jax.agents import start_policy
from usv_jax.training import runs
from usv_jax.training.callbacks import Callback
from usv_jax.world import colreg

EVAL_COLUMNS = ("success_rate", "collision_rate", "timeout_rate", "path_length_mean", "smoothness")

EPISODE_FIELDS = (
    "success",
    "collision",
    "out_of_area",
    "timeout",
    "steps",
    "time_to_goal",
    "path_length",
    "straight_line",
    "mean_abs_yaw_rate_deg",
    "heading_change_deg",
)


def make_policy_eval(algo, env, env_params, n_episodes: int, record: bool = False):
    """Pure ``run(policy_params, key) -> dict of [n_episodes] arrays`` (plus ``track``
    [steps, n_episodes, 2] with ``record``; with target vessels, ``traffic_*`` per-step
    arrays [steps, n_episodes(, targets)] for :func:`traffic_summary`)."""
    steps = int(env_params.max_steps)
    idx = jnp.arange(n_episodes) % env.num_scenarios
    traffic = getattr(env, "has_traffic", False)
    rules = getattr(env, "colreg_params", None)  # the thresholds the env classifies with

    def encounters(state):
        vs = state.vessel
        p_os = jnp.stack([vs.x, vs.y], -1)
        v_os = jnp.stack(vs.ground_velocity(env.disturbance(state, env_params)), -1)
        ranges, kinds = jax.vmap(colreg.step_encounters, in_axes=(0, 0, 0, 0, None))(
            p_os, vs.psi, v_os, state.obstacles, rules
        )
        return {"psi": vs.psi, "speed": jnp.hypot(vs.u, vs.v), "ranges": ranges, "kinds": kinds.astype(jnp.int8)}

    def run(policy_params, key):
        obs, state = jax.vmap(env.reset_to, in_axes=(0, None))(idx, env_params)
        carry = algo.init_carry(n_episodes)
        zeros = jnp.zeros((n_episodes,))
        acc = {
            "alive": jnp.ones((n_episodes,), bool),
            "success": zeros,
            "collision": zeros,
            "out_of_area": zeros,
            "steps": zeros,
            "path_length": zeros,
            "heading": zeros,
        }

        def body(c, k):
            obs, state, carry, reset, acc = c
            carry, action = algo.act(policy_params, carry, obs, reset)
            prev_psi = state.vessel.psi
            obs, state_next, _, _, _, info = env.step_batch(k, state, action, env_params)
            alive = acc["alive"]
            a = alive.astype(jnp.float32)
            dpsi = jnp.angle(jnp.exp(1j * (jnp.where(info["done"], prev_psi, state_next.vessel.psi) - prev_psi)))
            new = {
                "alive": alive & ~info["done"],
                "success": acc["success"] + a * info["success"],
                "collision": acc["collision"] + a * info["collision"],
                "out_of_area": acc["out_of_area"] + a * info["out_of_area"],
                "steps": acc["steps"] + a,
                "path_length": jnp.where(alive, info["path_length"], acc["path_length"]),
                "heading": acc["heading"] + a * jnp.abs(dpsi),
            }
            track = jnp.where(alive[:, None], jnp.stack([state.vessel.x, state.vessel.y], -1), jnp.nan)
            seen = encounters(state) if traffic else None
            return (obs, state_next, carry, jnp.zeros_like(reset), new), (track if record else None, seen)

        init = (obs, state, carry, jnp.ones((n_episodes,), bool), acc)
        keys = jax.random.split(key, steps)
        # Step until every episode has ended (a while loop, not a scan over all max_steps:
        # a trained policy ends most episodes in half of them), recording into buffers of
        # the full length; rows after the end are NaN tracks and zeros, never read.
        example = jax.eval_shape(lambda c: body(c, keys[0])[1], init)
        fill = lambda x, v: jnp.full((steps, *x.shape), v, x.dtype)  # noqa: E731
        records = (
            None if example[0] is None else fill(example[0], jnp.nan),
            None if example[1] is None else jax.tree.map(lambda x: fill(x, 0), example[1]),
        )

        def more(loop):
            t, c, _ = loop
            return (t < steps) & jnp.any(c[4]["alive"])

        def advance(loop):
            t, c, rec = loop
            c, out = body(c, keys[t])
            rec = jax.tree.map(lambda buf, x: buf.at[t].set(x), rec, out)
            return t + 1, c, rec

        _, (_, _, _, _, acc), (tracks, seen) = jax.lax.while_loop(more, advance, (jnp.int32(0), init, records))
        dt = env_params.dt
        out = {k: acc[k] for k in ("success", "collision", "out_of_area", "steps", "path_length")}
        out["timeout"] = 1.0 - out["success"] - out["collision"] - out["out_of_area"]
        out["time_to_goal"] = jnp.where(out["success"] > 0, out["steps"] * dt, jnp.nan)
        out["straight_line"] = jnp.linalg.norm(env.pool_goal[idx] - env.pool_start[idx, :2], axis=-1)
        out["mean_abs_yaw_rate_deg"] = jnp.degrees(acc["heading"] / jnp.maximum(out["steps"], 1.0) / dt)
        out["heading_change_deg"] = jnp.degrees(acc["heading"])
        if record:
            out["track"] = tracks
        if traffic:
            out.update({f"traffic_{k}": v for k, v in seen.items()})
        return out

    return run


def traffic_summary(episodes: dict, rules: colreg.ColregParams | None = None) -> dict:
    """COLREG metrics of one seed's episodes with target vessels: per target and episode
    the encounter type (latched at entry), the minimum centre-to-centre distance and the
    compliance verdict of :func:`usv_jax.world.colreg.compliance`; aggregated into the
    near-miss rate (episodes closer than ``safe_distance`` to some target), the share of
    compliant encounters (all, and per type) and the mean minimum distance."""
    rules = colreg.ColregParams() if rules is None else rules
    verdicts, near, per_episode = [], [], []
    success = np.asarray(episodes["success"]) > 0.5
    for j, n in enumerate(np.asarray(episodes["steps"]).astype(int)):
        n = max(n, 1)
        per_target = colreg.episode_report(
            episodes["traffic_kinds"][:n, j],
            episodes["traffic_ranges"][:n, j],
            episodes["traffic_psi"][:n, j],
            episodes["traffic_speed"][:n, j],
            rules,
        )
        verdicts += per_target
        near.append(any(not v["safe"] for v in per_target))
        typed_here = [v for v in per_target if v["type"] != "none"]
        closest = min(v["min_distance"] for v in per_target)
        per_episode.append(
            {
                "types": [v["type"] for v in per_target],
                "min_distance": round(closest, 3),
                # passed: the goal without contact, never closer than the safe distance
                "passed": bool(success[j] and not near[-1]),
                "compliant": bool(all(v["compliant"] for v in typed_here)),
            }
        )
    typed = [v for v in verdicts if v["type"] != "none"]
    out = {
        "near_miss_rate": float(np.mean(near)),
        "encounters": len(typed),
        "compliance_rate": float(np.mean([v["compliant"] for v in typed])) if typed else float("nan"),
        "min_target_distance_mean": float(np.mean([v["min_distance"] for v in verdicts])),
    }
    for kind in colreg.ENCOUNTERS[1:]:
        of_kind = [v["compliant"] for v in typed if v["type"] == kind]
        out[f"compliance_{kind}"] = float(np.mean(of_kind)) if of_kind else float("nan")
    # Why the others were not: encounter counts per type and first failed check.
    out["violations"] = {
        kind: {r: n for r in colreg.VIOLATIONS if (n := sum(v["violation"] == r for v in typed if v["type"] == kind))}
        for kind in colreg.ENCOUNTERS[1:]
    }
    out["passed_rate"] = float(np.mean([e["passed"] for e in per_episode]))
    out["passed_and_compliant"] = int(sum(e["passed"] and e["compliant"] for e in per_episode))
    out["per_episode"] = per_episode  # for the imazu suite: episode i is case i + 1
    return out


def summarise(episodes: dict) -> dict:
    """Aggregates of one seed's episodes (numpy dict of [n] arrays)."""
    s = np.asarray(episodes["success"]) > 0.5
    path = np.asarray(episodes["path_length"])
    straight = np.asarray(episodes["straight_line"])
    return {
        "success_rate": float(np.mean(s)),
        "collision_rate": float(np.mean(episodes["collision"])),
        "out_of_area_rate": float(np.mean(episodes["out_of_area"])),
        "timeout_rate": float(np.mean(episodes["timeout"])),
        "path_length_mean": float(np.mean(path[s])) if s.any() else float("nan"),
        "path_length_ratio_mean": float(np.mean(path[s] / straight[s])) if s.any() else float("nan"),
        "time_to_goal_mean": float(np.nanmean(episodes["time_to_goal"])) if s.any() else float("nan"),
        "smoothness": float(np.mean(np.asarray(episodes["mean_abs_yaw_rate_deg"]))),
        "heading_change_deg_mean": float(np.mean(episodes["heading_change_deg"])),
        **(traffic_summary(episodes) if "traffic_kinds" in episodes else {}),
    }


def make_evaluator(algo, env, env_params, n_episodes: int, record: bool = False, params_like=None):
    """Jitted ``evaluate(policy_params_by_seed, key=None)`` for a stack of per-seed policy
    params (leading axis = seed), returning a list (per seed) of numpy episode dicts.

    With ``params_like`` (params of the shapes, dtypes and placement it will be called
    with), the program is compiled at once in a background thread, so a training run
    compiles its evaluation while it compiles and runs its first chunk instead of at its
    first evaluation."""
    run = jax.jit(jax.vmap(make_policy_eval(algo, env, env_params, n_episodes, record), in_axes=(0, None)))
    default_key = jax.random.key(12345)
    ahead = None
    if params_like is not None:
        pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="usv-jax-eval-compile")
        ahead = pool.submit(lambda: run.lower(params_like, default_key).compile())
        pool.shutdown(wait=False)

    def evaluate_seeds(policy_params_by_seed, key=None):
        key = default_key if key is None else key
        fn = run
        if ahead is not None:
            compiled = ahead.result()
            # A call with another placement (a gathered multi-process state) takes the jit path.
            if jax.tree.structure(policy_params_by_seed) == jax.tree.structure(params_like) and all(
                getattr(a, "sharding", None) == getattr(b, "sharding", None)
                for a, b in zip(jax.tree.leaves(policy_params_by_seed), jax.tree.leaves(params_like))
            ):
                fn = compiled
        out = jax.tree.map(np.asarray, fn(policy_params_by_seed, key))
        return [{k: v[i] for k, v in out.items()} for i in range(out["success"].shape[0])]

    return evaluate_seeds


def evaluate_params(algo, policy_params_by_seed, env, env_params, n_episodes: int, key=None, record: bool = False):
    """One-off :func:`make_evaluator` call."""
    return make_evaluator(algo, env, env_params, n_episodes, record)(policy_params_by_seed, key)


def report(per_seed, env, suite: str, out_dir: str | None = None, suffix: str = "") -> dict:
    """Aggregate per-seed episode dicts into the ``eval.json`` result; with ``out_dir`` write
    ``eval{suffix}.json``, ``eval{suffix}_episodes.csv`` and (when tracks were recorded)
    ``eval{suffix}_tracks.npz``."""
    episodes = len(per_seed[0]["success"])
    seeds = [summarise(e) for e in per_seed]
    with warnings.catch_warnings():  # a metric of successful episodes is NaN for seeds with none
        warnings.simplefilter("ignore", RuntimeWarning)
        agg = {k: float(np.nanmean([s[k] for s in seeds])) for k in seeds[0] if k not in ("per_episode", "violations")}
    if "violations" in seeds[0]:  # counts: summed over seeds, zeros left out as per seed
        agg["violations"] = {
            kind: {r: n for r in colreg.VIOLATIONS if (n := sum(s["violations"][kind].get(r, 0) for s in seeds))}
            for kind in seeds[0]["violations"]
        }
    result = {"suite": suite, "episodes": episodes, "seeds": len(seeds), **agg, "per_seed": seeds}
    if out_dir is not None:
        result["files"] = [f"eval{suffix}.json", f"eval{suffix}_episodes.csv"] + (
            [f"eval{suffix}_tracks.npz"] if "track" in per_seed[0] else []
        )
        runs.write_json(os.path.join(out_dir, f"eval{suffix}.json"), result)
        with open(os.path.join(out_dir, f"eval{suffix}_episodes.csv"), "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["seed", "episode", "scenario_seed", *EPISODE_FIELDS])
            for si, e in enumerate(per_seed):
                for j in range(episodes):
                    w.writerow(
                        [si, j, env.scenario_seeds[j % env.num_scenarios], *[float(e[k][j]) for k in EPISODE_FIELDS]]
                    )
        if "track" in per_seed[0]:
            np.savez_compressed(
                os.path.join(out_dir, f"eval{suffix}_tracks.npz"),
                tracks=np.stack([e["track"] for e in per_seed]),
                success=np.stack([e["success"] for e in per_seed]),
                scenario_seeds=np.asarray(env.scenario_seeds),
                suite=suite,
            )
    return result


def evaluate_state(
    cfg, algo, state, suite: str, episodes: int = 50, record: bool = True, out_dir: str | None = None, suffix: str = ""
) -> dict:
    """Evaluate the per-seed train ``state`` of an algorithm built from ``cfg`` on the
    held-out ``suite``; see :func:`report` for what is written to ``out_dir``."""
    if not isinstance(episodes, int) or isinstance(episodes, bool) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} is invalid: must be an integer >= 1")
    env, env_params = cfg.env.make_eval(suite)
    per_seed = evaluate_params(algo, algo.params_of(state), env, env_params, episodes, record=record)
    return report(per_seed, env, suite, out_dir, suffix)


def evaluate(run_dir: str, suite: str | None = None, episodes: int = 50, record: bool = True) -> dict:
    """Evaluate every seed of the run in ``run_dir`` (config + latest checkpoint) on the
    held-out ``suite`` (default: the run's own) and write the files of
    :func:`evaluate_state` into ``run_dir``: ``eval.json`` ... for the run's own suite,
    ``eval_<suite>.json`` ... for another, so the run's own result is never replaced."""
    cfg, algo, state = runs.load_run(run_dir)
    suite = suite or cfg.suite
    if suite is None:
        raise ValueError(f"suite=None is invalid for scenario {cfg.env.scenario!r}: name one of the held-out suites")
    suffix = "" if suite == cfg.suite else f"_{suite}"
    return evaluate_state(cfg, algo, state, suite, episodes, record, out_dir=run_dir, suffix=suffix)


def convergence(eval_rows, threshold=0.9):
    """Per seed: (env_steps, wall_s) of the first evaluation from which success stays at or
    above ``threshold``; None if never.  ``eval_rows``: dicts with seed, env_steps, wall_s,
    success_rate, in time order."""
    out = {}
    for seed in sorted({r["seed"] for r in eval_rows}):
        rows = [r for r in eval_rows if r["seed"] == seed]
        hit = None
        for i, r in enumerate(rows):
            if all(q["success_rate"] >= threshold for q in rows[i:]):
                hit = {"env_steps": r["env_steps"], "wall_s": r["wall_s"]}
                break
        out[seed] = hit
    return out


def _save_eval_history(out_dir, update, env_steps, per_seed, n_tracks: int = 8):
    """Tracks of the first ``n_tracks`` held-out episodes of every seed at this evaluation
    (``eval_history/update_XXXXXX.npz``), for pictures of the policy as training goes on."""
    os.makedirs(os.path.join(out_dir, "eval_history"), exist_ok=True)
    np.savez_compressed(
        os.path.join(out_dir, "eval_history", f"update_{update:06d}.npz"),
        tracks=np.stack([e["track"][:, :n_tracks] for e in per_seed]),
        success=np.stack([e["success"][:n_tracks] for e in per_seed]),
        update=update,
        env_steps=env_steps,
    )


BEST_DIR = "best"  # in a run directory: seed<i>.msgpack and best.json, written by EvalCallback
# In a run with keep_policies: update_XXXXXX/seed<i>.msgpack, every evaluation's policies.
POLICIES_DIR = "policies"


def best_rows(rows) -> dict:
    """Per seed, the evaluation row with the highest held-out success (the earliest of equals)."""
    best = {}
    for r in rows:
        if r["seed"] not in best or r["success_rate"] > best[r["seed"]]["success_rate"]:
            best[r["seed"]] = r
    return best


def _save_policies(directory: str, params, seeds=None) -> None:
    """``directory``/seed<i>.msgpack: the policy of each seed of ``params`` (seed axis
    first), or of those in ``seeds`` only."""
    os.makedirs(directory, exist_ok=True)
    for s in range(jax.tree.leaves(params)[0].shape[0]) if seeds is None else seeds:
        start_policy.save(
            os.path.join(directory, f"seed{s}.msgpack"), jax.tree.map(lambda x, s=s: np.asarray(x[s]), params)
        )


def _load_policies(directory: str, seeds: int, like, field: str):
    """The policies :func:`_save_policies` wrote, stacked on a leading seed axis, checked
    against ``like`` (the run's own stacked parameters)."""
    per_seed = [
        start_policy.load(
            os.path.join(directory, f"seed{s}.msgpack"), jax.tree.map(lambda x, s=s: x[s], like), field=field
        )
        for s in range(seeds)
    ]
    return jax.tree.map(lambda *x: jnp.stack(x), *per_seed)


def best_params(run_dir: str):
    """(config, algorithm, per-seed policy parameters stacked on a leading axis, best.json)
    of the best evaluation of each seed of the run in ``run_dir``."""
    cfg, algo, state = runs.load_run(run_dir)
    info = runs.read_json(os.path.join(run_dir, BEST_DIR, "best.json"))
    params = _load_policies(os.path.join(run_dir, BEST_DIR), cfg.seeds, algo.params_of(state), "best policy")
    return cfg, algo, params, info


def kept_policies(run_dir: str):
    """(config, algorithm, the updates, a loader) of a run trained with ``keep_policies``:
    ``load(update)`` gives the per-seed policy parameters (stacked on a leading axis) of
    the evaluation after that update.  The updates are sorted, those with every seed's
    policy only (so it may read a run in progress); the loader reads one
    evaluation at a time, so a long run's history need not fit in memory at once."""
    root = os.path.join(run_dir, POLICIES_DIR)
    if not os.path.isdir(root):
        raise ValueError(f"run_dir={run_dir!r} has no {POLICIES_DIR}/: train it with keep_policies=true")
    cfg, algo, state = runs.load_run(run_dir)
    # Only evaluations with every seed's file: one being written (a run in progress, or
    # killed during the write and not yet resumed) is left out.
    updates = sorted(
        int(d.split("_")[1])
        for d in os.listdir(root)
        if d.startswith("update_")
        and all(os.path.exists(os.path.join(root, d, f"seed{s}.msgpack")) for s in range(cfg.seeds))
    )
    like = algo.params_of(state)

    def load(update: int):
        return _load_policies(os.path.join(root, f"update_{update:06d}"), cfg.seeds, like, "kept policy")

    return cfg, algo, updates, load


class EvalCallback(Callback):
    """Held-out evaluation of every seed every ``cfg.eval_every`` chunks and at the end, on
    ``cfg.suite`` (nothing if the scenario has no held-out suite).  Its rows are kept in
    ``run.meta["eval_rows"]`` so a resumed run's summary covers the whole run."""

    def on_start(self, run):
        self.suite, self.last_episodes = run.cfg.suite, None
        run.meta.setdefault("eval_rows", [])
        if self.suite is None:
            return
        self.path = os.path.join(run.out_dir, runs.EVAL_CURVE)
        if run.resumed:
            runs.truncate_rows(self.path, "update", run.start_update)
        # Tracks are recorded at every evaluation so the final one doubles as eval.json.
        self.env, env_params = run.cfg.env.make_eval(self.suite)
        like = run.algo.params_of(run.state)
        self.evaluator = make_evaluator(run.algo, self.env, env_params, run.cfg.eval_episodes, True, like)

    def on_chunk(self, run, chunk):
        if self.suite is None or not chunk.due(run.cfg.eval_every):
            return
        self.last_episodes = self.evaluator(run.algo.params_of(run.state))
        rows = [
            {
                "update": chunk.update,
                "env_steps": chunk.env_steps,
                "wall_s": round(chunk.wall_s, 3),
                "seed": s,
                **{k: summary[k] for k in EVAL_COLUMNS},
            }
            for s, summary in enumerate(map(summarise, self.last_episodes))
        ]
        run.meta["eval_rows"] = run.meta["eval_rows"] + rows
        _save_eval_history(run.out_dir, chunk.update, chunk.env_steps, self.last_episodes)
        if run.cfg.keep_policies:
            kept = os.path.join(run.out_dir, POLICIES_DIR, f"update_{chunk.update:06d}")
            _save_policies(kept, run.algo.params_of(run.state))
        self._keep_best(run, rows)
        runs.append_rows(self.path, list(rows[0]), [list(r.values()) for r in rows])
        success = float(np.mean([r["success_rate"] for r in rows]))
        chunk.line.append(f"eval success {success:5.3f} ({self.suite})")
        chunk.extra["eval/success_rate"] = success

    def _keep_best(self, run, rows):
        """Save the policy of each seed whose success beats its best before (``meta``'s rows
        are the run's whole history, also after a resume, which replays the same chunks)."""
        before = best_rows(run.meta["eval_rows"][: len(run.meta["eval_rows"]) - len(rows)])
        better = [
            r["seed"] for r in rows if r["seed"] not in before or r["success_rate"] > before[r["seed"]]["success_rate"]
        ]
        if not better:
            return  # best/ already holds this history's best
        best_dir = os.path.join(run.out_dir, BEST_DIR)
        _save_policies(best_dir, run.algo.params_of(run.state), better)
        best = best_rows(run.meta["eval_rows"])
        runs.write_json(
            os.path.join(best_dir, "best.json"),
            {"suite": self.suite, "metric": "success_rate", "seeds": [best[s] for s in sorted(best)]},
        )

    def on_end(self, run, summary):
        rows = run.meta["eval_rows"]
        if self.suite is None:
            return
        if rows:
            last = [r for r in rows if r["update"] == rows[-1]["update"]]
            summary["eval_suite"] = self.suite
            summary["eval_success_rate"] = float(np.mean([r["success_rate"] for r in last]))
            summary["eval_success_rate_per_seed"] = [r["success_rate"] for r in last]
            summary["convergence_90"] = {str(k): v for k, v in convergence(rows).items()}
        if self.last_episodes is None:  # resumed after the last chunk: nothing ran here
            self.last_episodes = self.evaluator(run.algo.params_of(run.state))
        report(self.last_episodes, self.env, self.suite, run.out_dir)
