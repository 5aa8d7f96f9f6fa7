"""Command line: ``usv-jax demo | bench env | maneuver``.

``demo`` is the main job until the trainers land: a batch of boats driven by the scripted
reactive controller on a scenario, a printed summary, and a run directory with
``summary.json`` and ``demo.png`` (scenario, trajectory and lidar fan).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _machine() -> dict:
    import jax

    return {"jax": jax.__version__, "backend": jax.default_backend(),
            "devices": [str(d) for d in jax.devices()], "cpu": _cpu_model(),
            "cpu_count": os.cpu_count(), "python": platform.python_version()}


def _rollout_first_episodes(env, params, num_boats: int, seed: int):
    """Run ``num_boats`` boats for ``max_steps`` steps with the reactive controller and
    return per-step arrays (numpy) of positions, done flags and outcomes."""
    import jax
    import jax.numpy as jnp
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
            out = {"x": x, "y": y, "done": info["done"], "success": info["success"],
                   "collision": info["collision"], "out_of_area": info["out_of_area"],
                   "path_length": info["path_length"], "episode_length": info["episode_length"],
                   "episode_return": info["episode_return"], "scenario": info["scenario_index"]}
            return (obs, state), out

        _, traj = jax.lax.scan(body, (obs, state), jax.random.split(k1, steps))
        return traj

    traj = jax.tree.map(np.asarray, run(jax.random.key(seed)))
    first_end = np.argmax(traj["done"], axis=0)  # every first episode ends within max_steps
    pick = lambda name: traj[name][first_end, np.arange(num_boats)]
    return traj, first_end, {k: pick(k) for k in ("success", "collision", "out_of_area", "path_length",
                                                   "episode_length", "episode_return", "scenario")}


def cmd_demo(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import jax
    import jax.numpy as jnp
    import matplotlib.pyplot as plt
    import numpy as np

    from usv_jax import USVEnv
    from usv_jax.analysis.plots import plot_lidar, plot_scenario, plot_trajectory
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
        "scenario": args.scenario, "boats": args.boats, "controller": "scripted reactive",
        "success_rate": float(ep["success"].mean()), "collision_rate": float(ep["collision"].mean()),
        "out_of_area_rate": float(ep["out_of_area"].mean()),
        "timeout_rate": float(1 - ep["success"].mean() - ep["collision"].mean() - ep["out_of_area"].mean()),
        "path_length_mean_m": float(ep["path_length"][ep["success"]].mean()) if ep["success"].any() else None,
        "episode_return_mean": float(ep["episode_return"].mean()),
        "boat_steps": int(steps), "wall_seconds_incl_compile": wall, "machine": _machine(),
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
    plot_scenario(ax, obstacles, sc.start, sc.goal, float(params.success_radius), area=sc.area,
                  title=f"{args.scenario} seed {sc.seed}: scripted controller")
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
    from usv_jax.bench import bench_env

    rows = bench_env(args.scenario, [int(b) for b in args.boats.split(",")], args.steps, args.repeats)
    result = {"benchmark": "env", "scenario": args.scenario, "steps_per_call": args.steps,
              "machine": _machine(), "rows": rows}
    print(f"env step throughput, scenario {args.scenario}, jax {result['machine']['jax']}, "
          f"{result['machine']['cpu']} ({result['machine']['cpu_count']} cores)")
    print(f"{'boats':>7} {'boat-steps/s':>14} {'ms/step':>9} {'compile s':>10}")
    for r in rows:
        print(f"{r['boats']:>7} {r['boat_steps_per_s']:>14,.0f} {r['ms_per_step']:>9.2f} {r['compile_s']:>10.1f}")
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
    be.add_argument("--repeats", type=int, default=3)
    be.add_argument("--json", default=None, help="also write the result to this file")
    be.set_defaults(func=cmd_bench_env)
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


if __name__ == "__main__":
    sys.exit(main())
