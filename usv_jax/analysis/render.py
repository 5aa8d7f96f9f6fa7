"""Episode animations: the boat, its lidar fan, the drifting obstacles and the track.

:func:`record_episodes` runs a run's deterministic policy (one seed) on the first
``episodes`` scenarios of a held-out suite and keeps every step's pose, obstacles and
lidar reading; :func:`animate` turns one recorded episode into a matplotlib
``FuncAnimation`` (in a notebook: ``HTML(anim.to_jshtml())``); :func:`save` writes it as a
GIF (Pillow, always there with matplotlib) or an MP4 (where ffmpeg exists).
``usv-jax render RUN_DIR --suite NAME --episodes K --out ep.gif`` does all three, the
episodes one after another in one file.
"""

from __future__ import annotations

import os
import shutil

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import animation
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.patches import Circle, Polygon

from usv_jax.analysis.plots import FLOAT, ISLAND, STATIC, _ax
from usv_jax.sensors import lidar


def record_episodes(cfg, algo, policy_params, suite: str, episodes: int = 1) -> dict:
    """Per step of ``episodes`` held-out episodes (numpy, time-major): ``pose`` [T, K, 3],
    ``alive`` [T, K], ``circle_center`` [T, K, C, 2], ``poly_vertices`` [T, K, P, V, 2],
    ``distance`` [T, K, rays], plus the episodes' ``outcome`` and the static obstacle masks."""
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} is invalid: must be an integer >= 1")
    env, env_params = cfg.env.make_eval(suite)
    idx = jnp.arange(episodes) % env.num_scenarios
    steps = int(env_params.max_steps)

    @jax.jit
    def run(key):
        obs, state = jax.vmap(env.reset_to, in_axes=(0, None))(idx, env_params)

        def body(c, k):
            obs, state, carry, reset, alive = c
            pose = jnp.stack([state.vessel.x, state.vessel.y, state.vessel.psi], -1)
            reading = jax.vmap(lambda p, o: lidar.scan(p, o, env.lidar))(pose, state.obstacles)
            frame = {
                "pose": pose,
                "alive": alive,
                "circle_center": state.obstacles.circle_center,
                "poly_vertices": state.obstacles.poly_vertices,
                "distance": reading.distance,
            }
            carry, action = algo.act(policy_params, carry, obs, reset)
            obs, state, _, _, _, info = env.step_batch(k, state, action, env_params)
            outcome = jnp.where(info["success"], 1, jnp.where(info["collision"], 2, jnp.where(info["done"], 3, 0)))
            return (obs, state, carry, jnp.zeros_like(reset), alive & ~info["done"]), (frame, outcome * alive)

        init = (obs, state, algo.init_carry(episodes), jnp.ones((episodes,), bool), jnp.ones((episodes,), bool))
        _, (frames, outcomes) = jax.lax.scan(body, init, jax.random.split(key, steps))
        return frames, outcomes

    frames, outcomes = jax.tree.map(np.asarray, run(jax.random.key(0)))
    names = {0: "timeout", 1: "success", 2: "collision", 3: "left the area"}
    ended = outcomes.max(axis=0)
    o = jax.tree.map(lambda a: np.asarray(a[np.asarray(idx)]), env.pool)
    return dict(
        frames,
        outcome=[names[int(v)] for v in ended],
        goal=np.asarray(env.pool_goal[idx]),
        circle_radius=o.circle_radius,
        circle_mask=o.circle_mask,
        circle_moving=o.circle_moving,
        poly_mask=o.poly_mask,
        poly_vertex_mask=o.poly_vertex_mask,
        area=np.asarray(env.pool_area[idx]),
        fov_deg=env.lidar.fov_deg,
        n_rays=env.lidar.n_rays,
        success_radius=float(env_params.success_radius),
        dt=float(env_params.dt),
        scenario_seeds=[env.scenario_seeds[int(i)] for i in np.asarray(idx)],
    )


def _ticks(rec: dict, episode: int, every: int) -> list:
    """Steps drawn for ``episode``: every ``every``-th while it runs, then its end twice."""
    last = int(rec["alive"][:, episode].sum())  # steps it ran; its last recorded pose is its end
    running = [(episode, t, t >= last - 1) for t in range(0, max(last, 1), every)]
    return running + [(episode, max(last - 1, 0), True)] * 2


def animate(rec: dict, episodes=None, every: int = 2, title: str = "", interval_ms: int = 50):
    """A ``FuncAnimation`` of the recorded ``episodes`` (default: all) one after another:
    obstacles where they drifted to, the lidar fan, the boat and its track so far."""
    episodes = range(len(rec["outcome"])) if episodes is None else episodes
    frames = [f for k in episodes for f in _ticks(rec, k, every)]
    fig, ax = plt.subplots(figsize=(5.5, 6.5), dpi=80)
    _ax(ax)
    ax.set_facecolor("#e8f1f8")
    angles = np.radians(np.linspace(-rec["fov_deg"] / 2, rec["fov_deg"] / 2, rec["n_rays"]))
    # The artists are made once and updated per frame (clearing the axes and drawing each
    # ray as a line of its own took about 0.3 s a frame): the rays are one collection and
    # the obstacles, which drift, one collection made again per frame.
    goal = ax.add_patch(Circle((0.0, 0.0), rec["success_radius"], fc="none", ec="tab:green", lw=1.5))
    rays = ax.add_collection(LineCollection([], colors="tab:red", linewidths=0.4, alpha=0.5))
    (track,) = ax.plot([], [], color="tab:blue", lw=1.5)
    (boat,) = ax.plot([], [], "k^", ms=7)
    shapes = [None]

    def draw(frame):
        k, t, done = frame
        x0, x1, y0, y1 = rec["area"][k]
        ax.set_xlim(y0, y1)
        ax.set_ylim(x0, x1)
        gx, gy = rec["goal"][k]
        goal.center = (gy, gx)
        patches = []
        for j in np.flatnonzero(rec["circle_mask"][k]):
            cx, cy = rec["circle_center"][t, k, j]
            fc = FLOAT if rec["circle_moving"][k, j] else STATIC
            patches.append(Circle((cy, cx), rec["circle_radius"][k, j], fc=fc, ec="k", lw=0.5))
        for j in np.flatnonzero(rec["poly_mask"][k]):
            verts = rec["poly_vertices"][t, k, j][rec["poly_vertex_mask"][k, j]]
            patches.append(Polygon(verts[:, ::-1], closed=True, fc=ISLAND, ec="k", lw=0.5))
        if shapes[0] is not None:
            shapes[0].remove()
        shapes[0] = ax.add_collection(PatchCollection(patches, match_original=True, zorder=1))
        pose, d = rec["pose"][t, k], rec["distance"][t, k]
        ends = pose[:2] + d[:, None] * np.stack([np.cos(pose[2] + angles), np.sin(pose[2] + angles)], -1)
        rays.set_segments([[(pose[1], pose[0]), (e[1], e[0])] for e in ends[::2]])
        xy = rec["pose"][: t + 1, k, :2]
        track.set_data(xy[:, 1], xy[:, 0])
        boat.set_data([pose[1]], [pose[0]])
        status = rec["outcome"][k] if done else f"t = {t * rec['dt']:.1f} s"
        head = f"{title} | " if title else ""
        ax.set_title(f"{head}#{rec['scenario_seeds'][k]} | {status}", fontsize=9)

    anim = animation.FuncAnimation(fig, draw, frames=frames, interval=interval_ms, blit=False)
    anim.n_frames, anim.frame_list, anim.draw_frame = len(frames), frames, draw
    return anim


def save(anim, path: str, fps: int = 20) -> str:
    """Write ``anim`` (from :func:`animate`) to ``path``: ``.gif`` with Pillow, ``.mp4``
    with ffmpeg (refused with a clear message where ffmpeg is missing)."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".gif", ".mp4"):
        raise ValueError(f"out={path!r} is invalid: the file must end in .gif or .mp4")
    fig = anim._fig
    if ext == ".mp4":
        if shutil.which("ffmpeg") is None:
            raise ValueError(f"out={path!r}: writing .mp4 needs ffmpeg on PATH; write a .gif instead")
        anim.save(path, writer=animation.FFMpegWriter(fps=fps))
    else:
        # Each frame drawn once: ``Animation.save`` draws the figure twice a frame (an idle
        # redraw, then the writer's own), which made a GIF take twice as long.
        from PIL import Image

        images = []
        for frame in anim.frame_list:
            anim.draw_frame(frame)
            fig.canvas.draw()
            # RGB, as matplotlib's PillowWriter keeps opaque frames: the GIF palette of an
            # RGBA frame merges the pale sea colour into the white around the axes.
            rgba = Image.frombuffer("RGBA", fig.canvas.get_width_height(), fig.canvas.buffer_rgba())
            images.append(rgba.convert("RGB"))
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    plt.close(fig)
    return path


def render_run(
    run_dir: str, out: str, suite: str | None = None, episodes: int = 1, seed: int = 0, every: int = 2
) -> dict:
    """Record ``episodes`` held-out episodes of seed ``seed`` of a run and write them, one
    after another, as one animation to ``out``.  Returns the frame count and outcomes."""
    from usv_jax.training.runs import load_run

    if os.path.splitext(out)[1].lower() not in (".gif", ".mp4"):
        raise ValueError(f"out={out!r} is invalid: the file must end in .gif or .mp4")
    cfg, algo, state = load_run(run_dir)
    suite = suite or cfg.suite
    if suite is None:
        raise ValueError(f"suite=None is invalid for scenario {cfg.env.scenario!r}: name a held-out suite")
    if not isinstance(seed, int) or not 0 <= seed < cfg.seeds:
        raise ValueError(f"seed={seed!r} is invalid: the run has seeds 0..{cfg.seeds - 1}")
    params = jax.tree.map(lambda x: x[seed], algo.params_of(state))
    rec = record_episodes(cfg, algo, params, suite, episodes)
    anim = animate(rec, every=every, title=f"{cfg.algo} seed {seed} | {suite}")
    n = anim.n_frames
    save(anim, out)
    return {"frames": n, "outcomes": rec["outcome"], "path": out}
