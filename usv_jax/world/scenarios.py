"""Scenario generation (host side, numpy): obstacle layouts, start, goal and area.

Families, each with fixed slot counts so every seed of a family stacks into one array:

- ``open_water``: no obstacles, goal 60-100 m away in any direction (learning tests);
- ``two_goals``: no obstacles, start at the origin heading +x, goal 40 m away at 70 degrees
  to port or to starboard (by seed): with the goal shown only at the first step
  (``USVEnv(goal_cue_steps=1)``) it is a one-bit memory task;
- ``paper_simple``: the paper's Fig. 10 - a route of 180-200 m between two islands
  (irregular polygons), with reefs (small polygons) and rocks (circles) along it;
- ``paper_complex``: Fig. 11 - the same route plus buoys, floating blocks (circles, most
  drifting with the current and a bounded random walk) and pontoons (rectangles, some
  drifting): 28 obstacles, 6 of them polygons;
- ``random``: circles and polygons scattered over the route at a density level
  (``low``, ``medium``, ``high``).

Every scenario is feasible: a collision-free path for the hull (inflated by its half beam
plus a margin) from start to goal is checked by a flood fill on a 2 m grid, with the
moving obstacles at their start positions, and a layout that fails is redrawn; start and
goal keep ``clearance`` metres from every obstacle.  Seeds are plain integers: a scenario
is a pure function of (family, seed).

Held-out suites (``EVAL_SUITES``) come in two kinds, both out of every training pool's
reach (training seeds must lie below ``VALIDATION_SEED_BASE``, which the env enforces):

- test suites, named like the family (``paper_simple``), with seeds from
  ``EVAL_SEED_BASE`` = 1,000,000 upwards: what results report;
- validation suites, ``<family>_val`` (``paper_simple_val``), with seeds from
  ``VALIDATION_SEED_BASE`` = 900,000 upwards: what tuning selects on, so that no setting
  is chosen by its score on a suite that is then reported.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

EVAL_SEED_BASE = 1_000_000
VALIDATION_SEED_BASE = 900_000  # training pools draw seeds below it
DENSITIES = {"low": 0.5, "medium": 1.0, "high": 1.6}


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One layout.  Circles (x, y, r) [m]; polygons: lists of (x, y) vertices [m];
    start (x, y, psi) [m, m, rad]; goal (x, y) [m]; area (x_min, x_max, y_min, y_max) [m]."""

    name: str
    seed: int
    circles: np.ndarray
    circle_moving: np.ndarray
    polygons: tuple
    polygon_moving: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    area: np.ndarray
    # [n_polygons, 2] own velocity through the water of each polygon [m/s]: the target
    # vessels of the colreg_* families; None (all zeros) elsewhere.
    polygon_cruise: np.ndarray | None = None
    # [n_polygons, 3] each target vessel's draw for its own avoiding manoeuvre, used where
    # the env lets targets yield (:func:`scenario_obstacles`): a uniform number u (the
    # target manoeuvres if u < the env's ``target_yield``), the delay before its course
    # change [s] and the change [rad, + = starboard], 0 for a target the rules never ask
    # to manoeuvre; None elsewhere.
    polygon_turn: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class Family:
    n_circles: int
    n_polygons: int
    max_vertices: int


FAMILIES = {
    "open_water": Family(1, 1, 3),
    "two_goals": Family(1, 1, 3),
    "paper_simple": Family(6, 5, 10),
    "paper_complex": Family(22, 6, 10),
    "random": Family(24, 6, 8),
    # Open water with 1-3 target vessels (pentagon hulls) on straight courses.
    "colreg_headon": Family(1, 3, 5),
    "colreg_crossing": Family(1, 3, 5),
    "colreg_overtaking": Family(1, 3, 5),
    "colreg_mixed": Family(1, 3, 5),
    # One target that own ship stands on for (Rule 17): a crossing from port or a ship
    # overtaking her; a training family for the stand-on manoeuvre on its own.
    "colreg_standon": Family(1, 3, 5),
    # 1-3 targets on collision courses that all meet own ship at one point at one time, in
    # random directions: the geometry of the Imazu problems, drawn at random (a training
    # family for multi-ship encounters; see _converging_targets).
    "colreg_converging": Family(1, 3, 5),
    # The 22 Imazu cases (usv_jax.world.imazu) as a fixed evaluation family: suite seeds
    # EVAL_SEED_BASE + k are case k; it has no training pool.
    "imazu": Family(1, 3, 5),
}
COLREG_FAMILIES = (
    "colreg_headon",
    "colreg_crossing",
    "colreg_overtaking",
    "colreg_mixed",
    "colreg_standon",
    "colreg_converging",
)
TRAFFIC_FAMILIES = (*COLREG_FAMILIES, "imazu")
IMAZU_HULL_LENGTH = 8.0  # [m]
TARGET_SPEED_OS = 2.0  # the own-ship speed encounters are timed for: the small USV's design speed [m/s]

# Held-out suites: documented, fixed seed lists that no training pool can draw.  Each
# family has a test suite (its own name) and a validation suite (``_val``) of 50 seeds.
_HELD_OUT_FAMILIES = (
    "open_water",
    "paper_simple",
    "paper_complex",
    "random_low",
    "random_medium",
    "random_high",
    *COLREG_FAMILIES,
)
EVAL_SUITES = {
    **{name: (name, tuple(range(EVAL_SEED_BASE, EVAL_SEED_BASE + 50))) for name in _HELD_OUT_FAMILIES},
    **{
        f"{name}_val": (name, tuple(range(VALIDATION_SEED_BASE, VALIDATION_SEED_BASE + 50)))
        for name in _HELD_OUT_FAMILIES
    },
    "imazu": ("imazu", tuple(range(EVAL_SEED_BASE + 1, EVAL_SEED_BASE + 23))),  # never trained on
}


def family_of(name: str) -> tuple[str, float]:
    """(family, density) for a scenario name such as ``random_high``."""
    if name in ("open_water", "two_goals", "paper_simple", "paper_complex", *TRAFFIC_FAMILIES):
        return name, 1.0
    if name == "random":
        return "random", DENSITIES["medium"]
    if name.startswith("random_") and name[7:] in DENSITIES:
        return "random", DENSITIES[name[7:]]
    allowed = (
        ["open_water", "two_goals", "paper_simple", "paper_complex", "random"]
        + [f"random_{k}" for k in DENSITIES]
        + list(TRAFFIC_FAMILIES)
    )
    raise ValueError(f"scenario={name!r} is unknown: choose one of {allowed}")


def _blob(rng, cx, cy, radius, n_vertices, roughness):
    """A star-shaped (hence simple) irregular polygon around (cx, cy)."""
    ang = np.sort(rng.uniform(0, 2 * np.pi, n_vertices))
    rad = radius * (1.0 + roughness * rng.uniform(-1, 1, n_vertices))
    return [(cx + r * np.cos(a), cy + r * np.sin(a)) for a, r in zip(ang, rad)]


def _rectangle(cx, cy, length, width, angle):
    c, s = np.cos(angle), np.sin(angle)
    pts = [(-length / 2, -width / 2), (length / 2, -width / 2), (length / 2, width / 2), (-length / 2, width / 2)]
    return [(cx + c * x - s * y, cy + s * x + c * y) for x, y in pts]


def _route(rng):
    length = rng.uniform(180.0, 200.0)  # start to goal [m]
    start = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), 0.0])
    bearing = rng.uniform(-0.08, 0.08)
    goal = start[:2] + length * np.array([np.cos(bearing), np.sin(bearing)])
    start[2] = bearing + rng.uniform(-0.5, 0.5)
    area = np.array([-40.0, goal[0] + 40.0, -90.0, 90.0])
    return start, goal, area


def _along(rng, start, goal, lo, hi, lateral):
    """A point a fraction lo..hi of the way from start to goal, offset sideways."""
    f = rng.uniform(lo, hi)
    p = start[:2] + f * (goal - start[:2])
    d = (goal - start[:2]) / np.linalg.norm(goal - start[:2])
    n = np.array([-d[1], d[0]])
    return p + rng.uniform(-lateral, lateral) * n


def _islands(rng, start, goal):
    """Two islands flanking the route, leaving a channel of at least ~50 m."""
    polys = []
    for side in (-1.0, 1.0):
        p = _along(rng, start, goal, 0.35, 0.65, 0.0)
        d = (goal - start[:2]) / np.linalg.norm(goal - start[:2])
        n = np.array([-d[1], d[0]])
        radius = rng.uniform(18.0, 26.0)
        c = p + side * n * (radius + rng.uniform(28.0, 40.0))
        polys.append(_blob(rng, c[0], c[1], radius, 10, 0.25))
    return polys


def _hull(x, y, psi, length):
    """A target vessel's outline: a pointed pentagon of ``length`` and beam length / 3.5."""
    half_b = length / 7.0
    body = [
        (length / 2, 0.0),
        (length / 4, half_b),
        (-length / 2, half_b),
        (-length / 2, -half_b),
        (length / 4, -half_b),
    ]
    c, s = np.cos(psi), np.sin(psi)
    return [(x + c * bx - s * by, y + s * bx + c * by) for bx, by in body]


ENCOUNTER_KINDS = ("head_on", "give_way", "stand_on", "overtaking", "overtaken")


def _target(kind: str, rng, start, goal, turn_rng=None):
    """One target vessel on a straight course that meets own ship's route.

    Own ship is assumed to hold its course to the goal at ``TARGET_SPEED_OS``; the target
    reaches the point of that route where own ship is after a meeting time T ~ U(25, 50) s,
    offset sideways by up to 8 m (the DCPA if nobody manoeuvres), with a course and speed
    drawn for ``kind`` (relative to own ship's route direction):

    - ``head_on``: reciprocal course +- 10 deg, 1.0-2.5 m/s;
    - ``give_way`` / ``stand_on``: crossing from starboard / port, course 45-135 deg off own
      ship's route towards the other side, 1.0-2.5 m/s;
    - ``overtaking``: own ship comes up on a slower target (same course +- 10 deg, 0.3-0.6
      of own speed); ``overtaken``: a faster one (1.5-1.9x) comes up from astern.

    Drawn from ``turn_rng`` (a stream of its own, so the geometry is the same whether or
    not targets yield): the target's own manoeuvre where the rules ask for one, begun
    after U(0.1, 0.4) of the meeting time at :data:`usv_jax.world.obstacles.TARGET_TURN_RATE`:
    in a head-on encounter a starboard turn of 20-40 deg (Rule 14), as the give-way vessel
    of a crossing in which own ship stands on 40-70 deg to starboard, passing astern of her
    (Rules 15-16), and overtaking own ship 15-25 deg away from her side (Rule 13).

    Returns (hull vertices at t = 0, cruise velocity (vx, vy) [m/s], turn draw (u, delay
    [s], course change [rad]))."""
    d = (goal - start[:2]) / np.linalg.norm(goal - start[:2])
    route = np.arctan2(d[1], d[0])
    n = np.array([-d[1], d[0]])  # +n is own ship's starboard side
    v_os = TARGET_SPEED_OS
    t_meet = rng.uniform(25.0, 50.0)
    offset = rng.uniform(-8.0, 8.0)
    meet = start[:2] + v_os * t_meet * d + offset * n
    if kind == "head_on":
        course, speed = route + np.pi + np.radians(rng.uniform(-10.0, 10.0)), rng.uniform(1.0, 2.5)
    elif kind in ("give_way", "stand_on"):
        off = np.radians(rng.uniform(45.0, 135.0))
        # From starboard (give-way) the target heads to own ship's port side: -off.
        course, speed = route + (-off if kind == "give_way" else off), rng.uniform(1.0, 2.5)
    elif kind == "overtaking":
        course, speed = route + np.radians(rng.uniform(-10.0, 10.0)), v_os * rng.uniform(0.3, 0.6)
    elif kind == "overtaken":
        course, speed = route + np.radians(rng.uniform(-10.0, 10.0)), v_os * rng.uniform(1.5, 1.9)
    else:
        raise ValueError(f"kind={kind!r} is invalid: choose one of {ENCOUNTER_KINDS}")
    velocity = speed * np.array([np.cos(course), np.sin(course)])
    x0, y0 = meet - velocity * t_meet
    hull = _hull(x0, y0, course, rng.uniform(5.0, 12.0))
    u, delay, size = turn_rng.uniform(size=3) if turn_rng is not None else (1.0, 0.0, 0.0)
    change = {
        "head_on": 20.0 + 20.0 * size,
        "stand_on": 40.0 + 30.0 * size,
        "overtaken": (15.0 + 10.0 * size) * (1.0 if offset >= 0 else -1.0),
    }.get(kind, 0.0)
    return hull, velocity, (u, (0.1 + 0.3 * delay) * t_meet, np.radians(change))


_FAMILY_KINDS = {
    "colreg_headon": ("head_on",),
    "colreg_crossing": ("give_way", "stand_on"),
    "colreg_overtaking": ("overtaking", "overtaken"),
    "colreg_mixed": ENCOUNTER_KINDS,
    "colreg_standon": ("stand_on", "overtaken"),
}


def _converging_targets(rng, start, goal) -> tuple:
    """1-3 target vessels that, if nobody manoeuvres, all meet own ship (holding her route at
    ``TARGET_SPEED_OS``) at one point after one meeting time T ~ U(35, 50) s: the
    construction of the Imazu cases (:mod:`usv_jax.world.imazu`), with the courses and
    speeds drawn instead of taken from its table.  Each target, independently: with
    probability 0.2 a slow one that own ship overtakes (course within 15 deg of her route,
    0.3-0.5 of her speed, as Imazu's 5.6 of 14.4 kn), otherwise a course 20-340 deg off her
    route (head-on, crossing from either side, fine crossings from ahead) at 0.75-1.25 of
    her speed; each meets the point up to 3 m to either side (DCPA 0-3 m), with an 8 m hull.
    Targets keep course and speed (turn draws of 0), as in the Imazu problems.

    Returns (hulls, cruise velocities [n, 2] [m/s], turn draws [n, 3])."""
    d = (goal - start[:2]) / np.linalg.norm(goal - start[:2])
    route = np.arctan2(d[1], d[0])
    n = np.array([-d[1], d[0]])
    t_meet = rng.uniform(35.0, 50.0)
    meet = start[:2] + TARGET_SPEED_OS * t_meet * d
    hulls, cruise = [], []
    for _ in range(int(rng.integers(1, 4))):
        if rng.uniform() < 0.2:
            course, speed = route + np.radians(rng.uniform(-15.0, 15.0)), TARGET_SPEED_OS * rng.uniform(0.3, 0.5)
        else:
            course, speed = route + np.radians(rng.uniform(20.0, 340.0)), TARGET_SPEED_OS * rng.uniform(0.75, 1.25)
        velocity = speed * np.array([np.cos(course), np.sin(course)])
        x0, y0 = meet + rng.uniform(-3.0, 3.0) * n - velocity * t_meet
        hulls.append(_hull(x0, y0, course, IMAZU_HULL_LENGTH))
        cruise.append(velocity)
    return hulls, np.asarray(cruise), np.tile([1.0, 0.0, 0.0], (len(hulls), 1))


def _generate(family: str, density: float, rng, turn_rng=None) -> tuple:
    circles, cmov, polys, pmov = [], [], [], []
    if family in COLREG_FAMILIES:
        length = rng.uniform(180.0, 200.0)
        start, goal = np.zeros(3), np.array([length, 0.0])
        if family == "colreg_converging":
            area = np.array([-40.0, length + 40.0, -110.0, 110.0])  # crossing targets start up to 100 m abeam
            polys, cruise, turns = _converging_targets(rng, start, goal)
            return circles, cmov, polys, [True] * len(polys), start, goal, area, cruise, turns
        area = np.array([-40.0, length + 40.0, -90.0, 90.0])
        kinds = _FAMILY_KINDS[family]
        count = int(rng.integers(2, 4)) if family == "colreg_mixed" else 1
        cruise, turns = [], []
        for kind in rng.choice(kinds, size=count):
            hull, velocity, turn = _target(str(kind), rng, start, goal, turn_rng)
            polys.append(hull)
            cruise.append(velocity)
            turns.append(turn)
        pmov += [True] * len(polys)
        return circles, cmov, polys, pmov, start, goal, area, np.asarray(cruise), np.asarray(turns)
    if family == "open_water":
        dist = rng.uniform(60.0, 100.0)
        bearing = rng.uniform(-np.pi, np.pi)
        goal = dist * np.array([np.cos(bearing), np.sin(bearing)])
        start = np.array([0.0, 0.0, bearing + rng.uniform(-np.pi / 2, np.pi / 2)])
        area = np.array([-130.0, 130.0, -130.0, 130.0])
        return circles, cmov, polys, pmov, start, goal, area, None, None
    if family == "two_goals":
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        goal = 40.0 * np.array([np.cos(np.radians(70.0)), side * np.sin(np.radians(70.0))])
        return circles, cmov, polys, pmov, np.zeros(3), goal, np.array([-60.0, 120.0, -90.0, 90.0]), None, None
    start, goal, area = _route(rng)
    if family in ("paper_simple", "paper_complex"):
        polys += _islands(rng, start, goal)
        n_reefs = 3 if family == "paper_simple" else 2
        for _ in range(n_reefs):
            c = _along(rng, start, goal, 0.2, 0.85, 22.0)
            polys.append(_blob(rng, c[0], c[1], rng.uniform(3.0, 6.0), 6, 0.3))
        pmov += [False] * len(polys)
        n_rocks = 6 if family == "paper_simple" else 4
        for _ in range(n_rocks):
            c = _along(rng, start, goal, 0.15, 0.9, 25.0)
            circles.append((c[0], c[1], rng.uniform(1.5, 3.0)))
            cmov.append(False)
    if family == "paper_complex":
        for i in range(2):  # pontoons
            c = _along(rng, start, goal, 0.25, 0.8, 30.0)
            polys.append(_rectangle(c[0], c[1], rng.uniform(8, 14), rng.uniform(2.5, 4), rng.uniform(0, np.pi)))
            pmov.append(i == 0)
        for _ in range(8):  # buoys
            c = _along(rng, start, goal, 0.1, 0.95, 35.0)
            circles.append((c[0], c[1], rng.uniform(0.5, 1.0)))
            cmov.append(False)
        for i in range(10):  # floating blocks
            c = _along(rng, start, goal, 0.15, 0.9, 30.0)
            circles.append((c[0], c[1], rng.uniform(1.0, 2.5)))
            cmov.append(i < 7)
    if family == "random":
        fam = FAMILIES["random"]
        n_c = int(round(min(fam.n_circles, 14 * density)))
        n_p = int(round(min(fam.n_polygons, 3 * density)))
        for _ in range(n_c):
            c = _along(rng, start, goal, 0.1, 0.9, 45.0)
            circles.append((c[0], c[1], rng.uniform(1.0, 4.0)))
            cmov.append(bool(rng.uniform() < 0.3))
        for _ in range(n_p):
            c = _along(rng, start, goal, 0.15, 0.85, 45.0)
            polys.append(_blob(rng, c[0], c[1], rng.uniform(4.0, 10.0), fam.max_vertices, 0.3))
            pmov.append(False)
    return circles, cmov, polys, pmov, start, goal, area, None, None


def _point_in_polygon(px, py, poly):
    poly = np.asarray(poly)
    inside = np.zeros(np.shape(px), bool)
    for i in range(len(poly)):
        (ax, ay), (bx, by) = poly[i], poly[(i + 1) % len(poly)]
        straddle = (ay > py) != (by > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = ax + (py - ay) * (bx - ax) / (by - ay)
        inside ^= straddle & (px < xc)
    return inside


def _segment_distance(px, py, a, b):
    ab = np.subtract(b, a)
    t = np.clip(((px - a[0]) * ab[0] + (py - a[1]) * ab[1]) / max(ab @ ab, 1e-12), 0, 1)
    return np.hypot(px - (a[0] + t * ab[0]), py - (a[1] + t * ab[1]))


def clearance_field(circles, polygons, px, py):
    """Distance [m] from points to the nearest obstacle (0 inside), float64."""
    d = np.full(np.shape(px), np.inf)
    for x, y, r in circles:
        d = np.minimum(d, np.maximum(np.hypot(px - x, py - y) - r, 0.0))
    for poly in polygons:
        dp = np.full(np.shape(px), np.inf)
        for i in range(len(poly)):
            dp = np.minimum(dp, _segment_distance(px, py, poly[i], poly[(i + 1) % len(poly)]))
        d = np.minimum(d, np.where(_point_in_polygon(px, py, poly), 0.0, dp))
    return d


def path_exists(circles, polygons, start, goal, area, inflate, resolution=2.0) -> bool:
    """Flood fill on a grid of the free space (obstacles inflated by ``inflate`` [m])."""
    xs = np.arange(area[0], area[1] + resolution, resolution)
    ys = np.arange(area[2], area[3] + resolution, resolution)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    # Half a cell diagonal more, so a free cell centre means the whole cell is free.
    free = clearance_field(circles, polygons, gx, gy) > inflate + resolution * 0.7072
    idx = lambda p: (int(round((p[0] - area[0]) / resolution)), int(round((p[1] - area[2]) / resolution)))
    s, g = idx(start), idx(goal)
    if not (free[s] and free[g]):
        return False
    reached = np.zeros_like(free)
    reached[s] = True
    while True:
        grown = reached.copy()
        grown[1:] |= reached[:-1]
        grown[:-1] |= reached[1:]
        grown[:, 1:] |= reached[:, :-1]
        grown[:, :-1] |= reached[:, 1:]
        grown &= free
        if grown[g]:
            return True
        if np.array_equal(grown, reached):
            return False
        reached = grown


def make_scenario(
    name: str, seed: int, *, hull_half_beam: float = 0.5, clearance: float = 10.0, max_tries: int = 50
) -> Scenario:
    """The scenario of family ``name`` for integer ``seed`` (feasible by check, see module doc)."""
    family, density = family_of(name)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r} is invalid: must be a non-negative integer")
    if family == "imazu":
        return _imazu_scenario(int(seed))
    rng = np.random.default_rng([int(seed), sum(map(ord, name))])
    turn_rng = np.random.default_rng([int(seed), sum(map(ord, name)), 1])
    for _ in range(max_tries):
        circles, cmov, polys, pmov, start, goal, area, cruise, turn = _generate(family, density, rng, turn_rng)
        pts_x = np.array([start[0], goal[0]])
        pts_y = np.array([start[1], goal[1]])
        clear = clearance_field(circles, polys, pts_x, pts_y)
        moving_ok = all(
            np.min(np.hypot(pts_x - x, pts_y - y)) - r > clearance + 10.0 for (x, y, r), m in zip(circles, cmov) if m
        )
        if (
            np.all(clear > clearance)
            and moving_ok
            and path_exists(circles, polys, start, goal, area, inflate=hull_half_beam + 1.0)
        ):
            return Scenario(
                name,
                int(seed),
                np.asarray(circles, np.float64).reshape(-1, 3),
                np.asarray(cmov, bool),
                tuple(np.asarray(p) for p in polys),
                np.asarray(pmov, bool),
                start,
                goal,
                area,
                cruise,
                turn,
            )
    raise RuntimeError(f"no feasible layout for scenario {name!r} seed {seed} in {max_tries} tries")


def _imazu_scenario(seed: int) -> Scenario:
    """Imazu case ``seed - EVAL_SEED_BASE`` (1-22) at the small-USV scale of
    :func:`usv_jax.world.imazu.case`, with 8 m hulls; not subject to the feasibility
    redraw (the cases are fixed; a head-on target starts at the goal and leaves it)."""
    from usv_jax.world import imazu

    k = seed - EVAL_SEED_BASE
    if not 1 <= k <= 22:
        raise ValueError(
            f"imazu seed={seed} is invalid: the Imazu family is an evaluation suite, seeds "
            f"{EVAL_SEED_BASE + 1}-{EVAL_SEED_BASE + 22} (cases 1-22); it cannot be trained on"
        )
    c = imazu.case(k, os_speed=TARGET_SPEED_OS)
    polys = [_hull(x, y, psi, IMAZU_HULL_LENGTH) for x, y, psi in c["ts_start"]]
    cruise = c["ts_speed"][:, None] * np.stack([np.cos(c["ts_start"][:, 2]), np.sin(c["ts_start"][:, 2])], -1)
    goal = c["goal"]
    area = np.array([-40.0, goal[0] + 40.0, -110.0, 110.0])
    return Scenario(
        "imazu",
        seed,
        np.zeros((0, 3)),
        np.zeros(0, bool),
        tuple(np.asarray(p) for p in polys),
        np.ones(len(polys), bool),
        c["os_start"],
        goal,
        area,
        cruise,
    )


def scenario_obstacles(sc: Scenario, target_yield: float = 0.0):
    """The scenario's obstacles padded to its family's slot counts; each target vessel whose
    draw falls below ``target_yield`` (a probability) makes her own avoiding manoeuvre
    (``Scenario.polygon_turn``), the others keep course and speed."""
    from usv_jax.world.obstacles import make_obstacles

    fam = FAMILIES[family_of(sc.name)[0]]
    turn = None
    if sc.polygon_turn is not None:
        draw = np.asarray(sc.polygon_turn, np.float64).reshape(-1, 3)
        turn = np.where(draw[:, :1] < target_yield, draw[:, 1:], 0.0)
    return make_obstacles(
        circles=sc.circles,
        polygons=sc.polygons,
        circle_moving=sc.circle_moving,
        polygon_moving=sc.polygon_moving,
        polygon_cruise=sc.polygon_cruise,
        polygon_turn=turn,
        n_circles=fam.n_circles,
        n_polygons=fam.n_polygons,
        max_vertices=fam.max_vertices,
    )


@functools.lru_cache(maxsize=64)
def scenario_pool(name: str, seeds: tuple, hull_half_beam: float = 0.5) -> tuple:
    """Scenarios for ``seeds`` (cached: pools are rebuilt for every env otherwise)."""
    return tuple(make_scenario(name, int(s), hull_half_beam=hull_half_beam) for s in seeds)
