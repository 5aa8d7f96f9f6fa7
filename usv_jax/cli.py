"""Command line: ``usv-jax train | sweep | report | eval | plot | export | render | bench env|train |
maneuver | demo``.

``train`` resolves a preset (``--algo``) plus explicit flags plus ``--set section.field=value``
overrides into a config, saves it in the run directory and runs the host loop
(:func:`usv_jax.runner.train`); ``--resume`` continues a stopped run exactly.
``sweep`` trains algorithms x scenarios with K vmapped seeds each and writes the comparison
table and figures (:mod:`usv_jax.sweep`); ``report`` rewrites them from a sweep
directory.  ``demo`` runs the scripted reactive controller (no learning) and draws a figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

from usv_jax import machine


def _rollout_first_episodes(env, params, num_boats: int, seed: int):
    """Run ``num_boats`` boats for ``max_steps`` steps with the reactive controller and
    return per-step arrays (numpy) of positions, done flags and outcomes."""
    import jax
    import numpy as np

    from usv_jax.agents.scripted import reactive_action

    steps = int(params.max_steps)
    act = jax.vmap(lambda o: reactive_action(o, env.lidar.n_rays, env.lidar.fov_deg))

    @jax.jit
    def run(key):
        k0, k1 = jax.random.split(key)
        obs, state = env.reset_batch(k0, num_boats, params)

        def body(carry, k):
            obs, state = carry
            x, y = state.vessel.x, state.vessel.y
            obs, state, reward, term, trunc, info = env.step_batch(k, state, act(obs), params)
            out = {
                "x": x,
                "y": y,
                "done": info["done"],
                "success": info["success"],
                "collision": info["collision"],
                "out_of_area": info["out_of_area"],
                "path_length": info["path_length"],
                "episode_length": info["episode_length"],
                "episode_return": info["episode_return"],
                "scenario": info["scenario_index"],
            }
            return (obs, state), out

        _, traj = jax.lax.scan(body, (obs, state), jax.random.split(k1, steps))
        return traj

    traj = jax.tree.map(np.asarray, run(jax.random.key(seed)))
    first_end = np.argmax(traj["done"], axis=0)  # every first episode ends within max_steps
    pick = lambda name: traj[name][first_end, np.arange(num_boats)]
    return (
        traj,
        first_end,
        {
            k: pick(k)
            for k in (
                "success",
                "collision",
                "out_of_area",
                "path_length",
                "episode_length",
                "episode_return",
                "scenario",
            )
        },
    )


def cmd_demo(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import jax
    import jax.numpy as jnp
    import matplotlib.pyplot as plt
    import numpy as np

    from usv_jax.analysis.plots import plot_lidar, plot_scenario, plot_trajectory
    from usv_jax.env import USVEnv
    from usv_jax.sensors import lidar

    os.makedirs(args.out, exist_ok=True)
    print(f"usv-jax demo: scenario={args.scenario} boats={args.boats} (scripted reactive controller)")
    t0 = time.time()
    env = USVEnv(args.scenario, pool_size=args.pool_size)
    params = env.default_params
    print(f"  built {env.num_scenarios} feasible scenarios in {time.time() - t0:.1f} s")
    t1 = time.time()
    traj, first_end, ep = _rollout_first_episodes(env, params, args.boats, args.seed)
    wall = time.time() - t1
    steps = traj["x"].shape[0] * args.boats
    summary = {
        "scenario": args.scenario,
        "boats": args.boats,
        "controller": "scripted reactive",
        "success_rate": float(ep["success"].mean()),
        "collision_rate": float(ep["collision"].mean()),
        "out_of_area_rate": float(ep["out_of_area"].mean()),
        "timeout_rate": float(1 - ep["success"].mean() - ep["collision"].mean() - ep["out_of_area"].mean()),
        "path_length_mean_m": float(ep["path_length"][ep["success"]].mean()) if ep["success"].any() else None,
        "episode_return_mean": float(ep["episode_return"].mean()),
        "boat_steps": int(steps),
        "wall_seconds_incl_compile": wall,
        "machine": machine.info(),
    }
    for k in ("success_rate", "collision_rate", "out_of_area_rate", "timeout_rate", "path_length_mean_m"):
        v = summary[k]
        print(f"  {k:>20}: {v:.3f}" if v is not None else f"  {k:>20}: n/a")
    print(f"  {steps} boat-steps in {wall:.1f} s (compile included)")
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    # Figure: boat 0's first episode, with the lidar fan a third of the way along.
    b = 0
    idx = int(ep["scenario"][b])
    sc = env.scenarios[idx]
    end = int(first_end[b]) + 1
    xy = np.stack([traj["x"][:end, b], traj["y"][:end, b]], -1)
    obstacles = jax.tree.map(lambda a: a[idx], env.pool)
    fig, ax = plt.subplots(figsize=(6, 7), dpi=150)
    plot_scenario(
        ax,
        obstacles,
        sc.start,
        sc.goal,
        float(params.success_radius),
        area=sc.area,
        title=f"{args.scenario} seed {sc.seed}: scripted controller",
    )
    outcome = "success" if ep["success"][b] else ("collision" if ep["collision"][b] else "failed")
    plot_trajectory(ax, xy, label=f"track ({outcome})", color="tab:blue")
    k = max(1, end // 3)
    heading = np.arctan2(xy[min(k + 1, end - 1), 1] - xy[k - 1, 1], xy[min(k + 1, end - 1), 0] - xy[k - 1, 0])
    pose = jnp.array([xy[k, 0], xy[k, 1], heading])
    plot_lidar(ax, pose, lidar.scan(pose, obstacles, env.lidar), every=3)
    fig.tight_layout()
    path = os.path.join(args.out, "demo.png")
    fig.savefig(path)
    plt.close(fig)
    print(f"  wrote {os.path.join(args.out, 'summary.json')} and {path}")
    return 0


def cmd_bench_env(args) -> int:
    from usv_jax.bench import bench_env, fmt_rate

    rows = bench_env(args.scenario, [int(b) for b in args.boats.split(",")], args.steps, args.seconds, args.repeats)
    result = {
        "benchmark": "env",
        "scenario": args.scenario,
        "steps_per_call": args.steps,
        "seconds_per_window": args.seconds,
        "repeats": args.repeats,
        "machine": machine.info(),
        "rows": rows,
    }
    m = result["machine"]
    print(f"env step throughput, scenario {args.scenario}, {machine.describe(m)}")
    print(f"{args.repeats} windows of >= {args.seconds:g} s each: median [min-max]")
    print(f"{'boats':>7} {'boat-steps/s median [range]':>32} {'ms/step':>9} {'compile s':>10}")
    for r in rows:
        rate = fmt_rate(r["boat_steps_per_s"], *r["boat_steps_per_s_range"])
        print(f"{r['boats']:>7} {rate:>32} {r['ms_per_step']:>9.2f} {r['compile_s']:>10.1f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return 0


def _config_flag(parser, flag: str, field, choices=None, shown=None):
    """``--flag`` for a config field: its help from the field's metadata, its value kept as
    text and coerced like a ``--set`` value (so errors name the field)."""
    help_text = field.metadata.get("help", "") if field.metadata else ""
    default = field.default if field.default is not dataclasses.MISSING else None
    if isinstance(default, bool):
        parser.add_argument(
            flag, action=argparse.BooleanOptionalAction, default=None, help=f"{help_text} (default: {default})"
        )
    else:
        if shown is None:
            shown = ",".join(default) if isinstance(default, tuple) else default
        parser.add_argument(
            flag,
            default=None,
            choices=choices,
            metavar=None if choices else "VALUE",
            help=f"{help_text} (default: {shown})",
        )


# Train flags besides --set: the run's own fields, and the env and agent fields users set most.
_TRAIN_PROMOTED = (("scenario", "env"), ("total_steps", "agent"), ("num_boats", "agent"))


def add_train_arguments(t):
    from usv_jax.agents.ppo import PPOConfig
    from usv_jax.training import config as C

    fields = {f.name: f for f in dataclasses.fields(C.TrainConfig)}
    _config_flag(t, "--algo", fields["algo"], choices=list(C.ALGOS))
    sources = {
        "env": {f.name: f for f in dataclasses.fields(C.EnvConfig)},
        "agent": {f.name: f for f in dataclasses.fields(PPOConfig)},
    }
    for name, section in _TRAIN_PROMOTED:
        shown = "the preset's" if section == "agent" else None  # each algorithm has its own
        _config_flag(t, "--" + name.replace("_", "-"), sources[section][name], shown=shown)
    for name, f in fields.items():
        if name not in ("algo", "env", "agent"):
            _config_flag(t, "--" + name.replace("_", "-"), f)
    t.add_argument(
        "--set",
        nargs="*",
        metavar="FIELD=VALUE",
        default=[],
        help="any other field: agent.lr=1e-3 env.n_rays=90 env.max_steps=200",
    )
    t.add_argument("--out", default="runs/train", help="run directory")
    t.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    t.add_argument("--quiet", action="store_true")
    _distributed_flags(t)


def _distributed_flags(ap):
    g = ap.add_argument_group("several processes (jax.distributed; only process 0 writes --out)")
    g.add_argument("--coordinator", metavar="HOST:PORT", help="process 0's address, the same for every process")
    g.add_argument("--num-processes", type=int, metavar="N", help="processes taking part")
    g.add_argument("--process-id", type=int, metavar="I", help="this process's index, 0..N-1")
    g.add_argument(
        "--distributed", action="store_true", help="join a cluster detected from SLURM or Open MPI (no other flag)"
    )


def _maybe_distributed(args):
    """Join the cluster the flags describe (before any JAX computation); True if joined."""
    given = [args.coordinator is not None, args.num_processes is not None, args.process_id is not None]
    if not any(given) and not args.distributed:
        return False
    if any(given) and not all(given):
        raise ValueError("--coordinator, --num-processes and --process-id go together: give all three or none")
    if all(given) and not 0 <= args.process_id < args.num_processes:
        raise ValueError(f"--process-id={args.process_id} is invalid: must lie in [0, --num-processes)")
    from usv_jax.training import distributed

    distributed.initialize(args.coordinator, args.num_processes, args.process_id)
    return True


def _train_overrides(args) -> list:
    """(flag, ``--set`` item) for each config flag the user gave, ``--set`` items last."""
    from usv_jax.training import config as C

    out = []
    for name, section in _TRAIN_PROMOTED:
        if getattr(args, name) is not None:
            out.append((name, f"{section}.{name}={json.dumps(getattr(args, name))}"))
    for f in dataclasses.fields(C.TrainConfig):
        if f.name not in ("algo", "env", "agent") and getattr(args, f.name) is not None:
            out.append((f.name, f"{f.name}={json.dumps(getattr(args, f.name))}"))
    return out + [("set", item) for item in args.set]


def _apply_flags(cfg, flags):
    """``cfg`` with the flags applied; an error names the flag its field came from."""
    from usv_jax.training import config as C

    try:
        return C.apply_overrides(cfg, [item for _, item in flags])
    except ValueError as e:
        for name, item in flags:
            if name != "set" and item.split("=", 1)[0].split(".")[-1] in str(e):
                raise ValueError(f"--{name.replace('_', '-')}: {e}") from None
        raise


def cmd_train(args) -> int:
    from usv_jax.training import distributed

    joined = _maybe_distributed(args)
    try:
        return _train(args, joined)
    finally:
        if joined:
            distributed.shutdown()


def _train(args, joined: bool) -> int:
    from usv_jax.runner import train
    from usv_jax.training import config as C
    from usv_jax.training import distributed
    from usv_jax.training.runs import read_config

    flags = _train_overrides(args)  # --algo picks the preset instead
    if args.resume and not distributed.is_primary():  # process 0 reads the run and sends its config
        cfg = None
    elif args.resume:  # the saved config, and what the flags change in it (the loop allows a longer run only)
        saved = read_config(args.out)
        if args.algo and args.algo != saved.algo:
            raise ValueError(
                f"resume: only agent.total_steps may change (to extend the run); {args.out} was "
                f"trained with algo {saved.algo!r}, not {args.algo!r}"
            )
        cfg = _apply_flags(saved, flags) if flags else None
    else:
        cfg = _apply_flags(C.preset(args.algo or "lstm_ppo"), flags)
    summary = train(cfg, args.out, resume=args.resume, verbose=not args.quiet)
    if joined and not distributed.is_primary():
        return 0 if summary is not None else 130
    if summary is None:
        print(f"stopped; continue with: usv-jax train --resume --out {args.out}", file=sys.stderr)
        return 130
    print(f"run directory: {args.out}")
    return 0


def add_sweep_arguments(ap, out_default="runs/sweep"):
    """The ``usv-jax sweep`` flags, one per :class:`~usv_jax.sweep.SweepConfig` field."""
    from usv_jax.sweep import SweepConfig

    for f in dataclasses.fields(SweepConfig):
        if f.name != "overrides":
            _config_flag(ap, "--" + f.name.replace("_", "-"), f)
    ap.add_argument(
        "--set",
        nargs="*",
        metavar="FIELD=VALUE",
        default=[],
        help="overrides: 'section.field=value' for every algorithm, 'algo:section.field=value' for one",
    )
    ap.add_argument("--bootstrap-reps", type=int, default=2000, help="bootstrap resamples per interval")
    ap.add_argument("--out", default=out_default)
    ap.add_argument("--quiet", action="store_true")
    return ap


def sweep_config(args):
    from usv_jax.sweep import SweepConfig
    from usv_jax.training.config import coerce_field

    values = {}
    for f in dataclasses.fields(SweepConfig):
        v = getattr(args, f.name, None)
        if f.name == "overrides" or v is None:
            continue
        values[f.name] = (
            tuple(x for x in v.split(",") if x) if isinstance(f.default, tuple) else coerce_field("sweep", f, v)
        )
    return SweepConfig(**values, overrides=tuple(args.set))


def cmd_sweep(args) -> int:
    from usv_jax.sweep import sweep

    sweep(sweep_config(args), args.out, verbose=not args.quiet, bootstrap_reps=args.bootstrap_reps)
    return 0


def cmd_report(args) -> int:
    from usv_jax.analysis.report import write

    if not os.path.exists(os.path.join(args.out, "sweep.json")):
        raise ValueError(f"out={args.out!r} has no sweep.json: is it a sweep directory?")
    write(args.out, reps=args.bootstrap_reps)
    return 0


def cmd_eval(args) -> int:
    from usv_jax.evaluation import evaluate

    r = evaluate(args.run_dir, args.suite, args.episodes)
    print(f"{args.run_dir}: suite {r['suite']}, {r['episodes']} episodes x {r['seeds']} seed(s)")
    for k in ("success_rate", "collision_rate", "timeout_rate", "path_length_mean", "time_to_goal_mean", "smoothness"):
        print(f"  {k:>18}: {r[k]:.3f}   per seed: {[round(s[k], 3) for s in r['per_seed']]}")
    print(f"  wrote {', '.join(r['files'])} in {args.run_dir}")
    return 0


def cmd_export(args) -> int:
    from usv_jax.policy import export

    header = export(args.run_dir, args.out, seed=args.seed)
    print(
        f"wrote {args.out}: {header['algo']} seed {header['seed']}, obs [B, {header['obs_size']}] -> "
        f"action [B, {header['action_size']}], carry shapes {header['carry_shapes']} (load with "
        "usv_jax.policy.load)"
    )
    return 0


def cmd_render(args) -> int:
    from usv_jax.analysis.render import render_run

    r = render_run(args.run_dir, args.out, args.suite, args.episodes, args.seed, args.every)
    print(f"wrote {r['path']}: {r['frames']} frames, episodes: {', '.join(r['outcomes'])}")
    return 0


def cmd_plot(args) -> int:
    from usv_jax.analysis.run_plots import plot_run

    if not os.path.exists(os.path.join(args.run_dir, "metrics.csv")):
        raise ValueError(f"run_dir={args.run_dir!r} has no metrics.csv: is it a run directory?")
    for p in plot_run(args.run_dir):
        print(f"wrote {p}")
    return 0


def cmd_bench_train(args) -> int:
    from usv_jax.bench import bench_train, fmt_rate

    rows = bench_train(
        args.algos.split(","),
        [int(b) for b in args.boats.split(",")],
        args.scenario,
        args.updates,
        args.seconds,
        args.repeats,
        overrides=args.set or (),
        ceiling=args.ceiling,
    )
    result = {
        "benchmark": "train",
        "overrides": args.set or [],
        "scenario": args.scenario,
        "seconds_per_window": args.seconds,
        "repeats": args.repeats,
        "machine": machine.info(),
        "rows": rows,
    }
    m = result["machine"]
    print(f"training throughput, scenario {args.scenario}, {machine.describe(m)}")
    print(f"{args.repeats} windows of >= {args.seconds:g} s each: median [min-max]")
    if args.ceiling:
        print("matmul ceiling: f32 matmul windows alternating with the training's; fraction per pair, median [range]")
    print("MFLOP/step: every cond at its cheapest-costliest branch; GFLOP/s and the fraction from the cheapest")
    print(
        f"{'algo':>9} {'boats':>6} {'env-steps/s median [range]':>30} {'MFLOP/step':>11} {'GFLOP/s':>8} "
        f"{'of ceiling':>16} {'compile s':>10}"
    )
    for r in rows:
        frac = r["fraction_of_matmul_ceiling"]
        frac_txt = "-" if frac is None else f"{frac['median']:.0%} [{frac['min']:.0%}-{frac['max']:.0%}]"
        print(
            f"{r['algo']:>9} {r['boats']:>6} {fmt_rate(r['env_steps_per_s'], *r['env_steps_per_s_range']):>30} "
            f"{r['flops_per_env_step']['total'] / 1e6:>5.2f}-{r['flops_per_env_step']['total_upper'] / 1e6:<5.2f} "
            f"{r['gflops']:>8.1f} {frac_txt:>16} {r['compile_s']:>10.1f}"
        )
        if frac is not None:
            mm = fmt_rate(frac["matmul_gflops"], *frac["matmul_gflops_range"]).strip()
            shape = "x".join(map(str, frac["matmul_shape"]))
            print(f"{'':>16} matmul {shape} (m x k x n) in the windows beside it: {mm} GFLOP/s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return 0


def cmd_maneuver(args) -> int:
    from usv_jax.dynamics import maneuvers, presets

    p = presets.get(args.preset)
    out = {"preset": args.preset}
    tc = maneuvers.turning_circle(p, args.turn)
    out["turning_circle"] = {k: v for k, v in tc.items() if k != "trajectory"}
    for a in args.zigzag:
        z = maneuvers.zigzag(p, a)
        out[f"zigzag_{a:g}"] = {k: v for k, v in z.items() if k != "trajectory"}
    print(json.dumps(out, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="usv-jax", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="scripted-controller rollout, summary and figure")
    d.add_argument("--scenario", default="paper_simple")
    d.add_argument("--boats", type=int, default=64)
    d.add_argument("--pool-size", type=int, default=32)
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--out", default="runs/demo")
    d.set_defaults(func=cmd_demo)
    b = sub.add_parser("bench", help="throughput benchmarks")
    bsub = b.add_subparsers(dest="what", required=True)
    be = bsub.add_parser("env", help="full env step: boat-steps/s at several batch sizes")
    be.add_argument("--scenario", default="paper_complex")
    be.add_argument("--boats", default="1,64,1024,4096")
    be.add_argument("--steps", type=int, default=50, help="steps per jitted call (lax.scan)")
    be.add_argument("--seconds", type=float, default=5.0, help="wall seconds per timed window (at least)")
    be.add_argument("--repeats", type=int, default=3, help="timed windows per row (median and range)")
    be.add_argument("--json", default=None, help="also write the result to this file")
    be.set_defaults(func=cmd_bench_env)
    bt = bsub.add_parser("train", help="training env-steps/s of each algorithm")
    bt.add_argument("--algos", default="lstm_ppo,ppo,a2c,sac")
    bt.add_argument("--boats", default="1024,4096")
    bt.add_argument("--scenario", default="paper_simple")
    bt.add_argument("--updates", type=int, default=3, help="updates per jitted call")
    bt.add_argument("--seconds", type=float, default=5.0, help="wall seconds per timed window (at least)")
    bt.add_argument("--repeats", type=int, default=3, help="timed windows per row (median and range)")
    bt.add_argument("--ceiling", action="store_true", help="also measure the matmul ceiling and the fraction reached")
    bt.add_argument("--set", nargs="*", metavar="FIELD=VALUE", help="overrides applied to every preset")
    bt.add_argument("--json", default=None)
    bt.set_defaults(func=cmd_bench_train)
    t = sub.add_parser("train", help="train an algorithm on a scenario (seeds vmapped)")
    add_train_arguments(t)
    t.set_defaults(func=cmd_train)
    sw = sub.add_parser("sweep", help="algorithms x scenarios x seeds, then Table 1 and figures")
    add_sweep_arguments(sw).set_defaults(func=cmd_sweep)
    rp = sub.add_parser("report", help="rewrite table1.* and the figures of a sweep directory")
    rp.add_argument("out")
    rp.add_argument("--bootstrap-reps", type=int, default=2000)
    rp.set_defaults(func=cmd_report)
    e = sub.add_parser("eval", help="deterministic evaluation of a run on a held-out suite")
    e.add_argument("run_dir")
    e.add_argument("--suite", default=None)
    e.add_argument("--episodes", type=int, default=50)
    e.set_defaults(func=cmd_eval)
    pl = sub.add_parser("plot", help="learning curves and evaluation tracks of a run")
    pl.add_argument("run_dir")
    pl.set_defaults(func=cmd_plot)
    x = sub.add_parser("export", help="serialise a run's deterministic policy (jax.export) for deployment")
    x.add_argument("run_dir")
    x.add_argument("--out", default="policy.bin")
    x.add_argument("--seed", type=int, default=0, help="which seed of the run")
    x.set_defaults(func=cmd_export)
    r = sub.add_parser("render", help="animate held-out episodes of a run (GIF, or MP4 with ffmpeg)")
    r.add_argument("run_dir")
    r.add_argument("--suite", default=None, help="held-out suite (default: the run's own)")
    r.add_argument("--episodes", type=int, default=1)
    r.add_argument("--seed", type=int, default=0, help="which seed of the run")
    r.add_argument("--every", type=int, default=2, help="env steps per frame")
    r.add_argument("--out", default="episode.gif")
    r.set_defaults(func=cmd_render)
    m = sub.add_parser("maneuver", help="turning circle and zig-zag of a vessel preset")
    m.add_argument("--preset", default="kvlcc2_l7")
    m.add_argument("--turn", type=float, default=35.0, help="rudder angle of the turning test [deg]")
    m.add_argument("--zigzag", type=float, nargs="*", default=[10.0, 20.0])
    m.set_defaults(func=cmd_maneuver)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as e:
        print(f"usv-jax: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a file that cannot be read or written, a full disk, a read-only directory
        where = f" ({e.filename})" if getattr(e, "filename", None) else ""
        print(
            f"usv-jax: error: {e.strerror or e}{where}: check the path, its permissions and the free disk space",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print("usv-jax: interrupted", file=sys.stderr)
        return 130


def entry():
    """The ``usv-jax`` console script: :func:`main`, and on an error an immediate exit after
    the one-line message (orbax's background tasks would otherwise print tracebacks while
    the interpreter shuts down)."""
    code = main()
    if code:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    entry()
