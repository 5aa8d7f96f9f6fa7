"""Obstacles as one padded pytree: circles and polygons with masks, their motion, and hull contact.

Shapes are fixed (``n_circles`` slots, ``n_polygons`` slots of ``max_vertices`` each), so a
batch of different scenarios is one array and everything ``vmap``s.  Unused slots are
masked; a polygon uses the first ``k`` vertex slots (mask true) and its edges join vertex i
to vertex (i + 1) mod k.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


@struct.dataclass
class Obstacles:
    """World-frame obstacles (m, m/s).

    circle_center [C, 2], circle_radius [C], circle_velocity [C, 2], circle_mask [C] bool,
    circle_moving [C] bool (drifts with the current plus a bounded random walk);
    poly_vertices [P, V, 2], poly_vertex_mask [P, V] bool, poly_velocity [P, 2],
    poly_mask [P] bool, poly_moving [P] bool (drifts with the current), poly_cruise [P, 2]
    (a moving polygon's own velocity through the water: a target vessel's course and
    speed; 0 for the drifting ones), poly_turn [P, 2] (a target vessel's one course
    change: seconds until it begins, and the change still to make [rad], + = to starboard;
    0 for a polygon that never turns).
    """

    circle_center: jax.Array
    circle_radius: jax.Array
    circle_velocity: jax.Array
    circle_mask: jax.Array
    circle_moving: jax.Array
    poly_vertices: jax.Array
    poly_vertex_mask: jax.Array
    poly_velocity: jax.Array
    poly_mask: jax.Array
    poly_moving: jax.Array
    poly_cruise: jax.Array
    poly_turn: jax.Array
    # Static: flat indices (polygon * max_vertices + vertex) of the edge slots that any
    # member of a batch uses; None means all.  Scenario pools set it so that padding
    # vertex slots cost nothing in the lidar and contact loops.
    edge_slots: tuple | None = struct.field(pytree_node=False, default=None)

    @property
    def n_circles(self) -> int:
        return self.circle_radius.shape[-1]

    @property
    def n_polygons(self) -> int:
        return self.poly_mask.shape[-1]

    def edge_components(self):
        """Polygon edges as separate coordinate arrays (ax, ay, bx, by [E] m, valid [E]) for
        one obstacle set, E = P * V, or the ``edge_slots`` subset.

        Built with a static roll and slices rather than gathers, and split into x and y
        early: XLA's CPU backend neither vectorises gathers nor arrays with a trailing axis
        of 2, and the lidar and contact read these for every boat every step.
        """
        vx, vy = self.poly_vertices[..., 0], self.poly_vertices[..., 1]  # [P, V]
        count = jnp.sum(self.poly_vertex_mask, axis=-1, keepdims=True)
        wraps = jnp.arange(vx.shape[-1]) + 1 >= count  # the last vertex joins the first

        def ends(c):
            return c, jnp.where(wraps, c[..., :1], jnp.roll(c, -1, axis=-1))

        (ax, bx), (ay, by) = ends(vx), ends(vy)
        valid = self.poly_vertex_mask & self.poly_mask[..., None]
        flat = [x.reshape(x.shape[:-2] + (-1,)) for x in (ax, ay, bx, by, valid)]
        if self.edge_slots is not None:
            flat = [_take_runs(x, self.edge_slots) for x in flat]
        return tuple(flat)

    def edge_polygon(self):
        """Polygon index of each edge returned by :meth:`edge_components`, numpy [E]."""
        flat = np.repeat(np.arange(self.poly_mask.shape[-1]), self.poly_vertices.shape[-2])
        return flat if self.edge_slots is None else flat[np.asarray(self.edge_slots)]


def _take_runs(x, slots):
    """``x[..., slots]`` for static sorted ``slots``, as slices of consecutive runs."""
    slots = np.asarray(slots)
    breaks = np.nonzero(np.diff(slots) != 1)[0] + 1
    runs = np.split(slots, breaks)
    return jnp.concatenate([x[..., r[0] : r[-1] + 1] for r in runs], axis=-1)


def _err(field, value, allowed):
    raise ValueError(f"make_obstacles: {field}={value!r} is invalid: {allowed}")


def make_obstacles(
    circles: Sequence = (),
    polygons: Sequence = (),
    *,
    circle_velocities=None,
    circle_moving=None,
    polygon_velocities=None,
    polygon_moving=None,
    polygon_cruise=None,
    polygon_turn=None,
    n_circles: int | None = None,
    n_polygons: int | None = None,
    max_vertices: int | None = None,
) -> Obstacles:
    """Build a padded :class:`Obstacles` from Python lists (host side, validated).

    circles: sequence of (x, y, radius) [m]; polygons: sequence of vertex lists
    [(x0, y0), (x1, y1), ...] with at least 3 vertices each (either winding).
    ``n_circles``, ``n_polygons`` and ``max_vertices`` fix the padded shapes (default: just
    large enough, with at least one slot each so shapes are never zero-sized).
    """
    circles = np.asarray(circles, np.float64).reshape(-1, 3) if len(circles) else np.zeros((0, 3))
    if not np.all(np.isfinite(circles)):
        _err("circles", circles.tolist(), "must be finite")
    if np.any(circles[:, 2] <= 0):
        _err("circles", circles.tolist(), "every radius must be > 0")
    polys = []
    for i, poly in enumerate(polygons):
        arr = np.asarray(poly, np.float64)
        if arr.ndim != 2 or arr.shape[1] != 2:
            _err(f"polygons[{i}]", poly, "must be a sequence of (x, y) vertices")
        if arr.shape[0] < 3:
            _err(f"polygons[{i}]", poly, "a polygon needs at least 3 vertices")
        if not np.all(np.isfinite(arr)):
            _err(f"polygons[{i}]", poly, "vertices must be finite")
        polys.append(arr)
    nc = max(1, len(circles)) if n_circles is None else n_circles
    np_ = max(1, len(polys)) if n_polygons is None else n_polygons
    nv = max([3] + [len(p) for p in polys]) if max_vertices is None else max_vertices
    if nc < len(circles) or nc < 1:
        _err("n_circles", nc, f"must be >= 1 and >= the {len(circles)} circles given")
    if np_ < len(polys) or np_ < 1:
        _err("n_polygons", np_, f"must be >= 1 and >= the {len(polys)} polygons given")
    if any(len(p) > nv for p in polys) or nv < 3:
        _err("max_vertices", nv, "must be >= 3 and >= the vertex count of every polygon")

    def per_item(values, count, width, name):
        if values is None:
            return np.zeros((count, width)) if width else np.zeros(count, bool)
        arr = np.asarray(values, np.float64 if width else bool)
        expect = (count, width) if width else (count,)
        if arr.shape != expect:
            _err(name, values, f"must have shape {expect} (one entry per obstacle given)")
        if width and not np.all(np.isfinite(arr)):
            _err(name, values, "must be finite")
        return arr

    cv = per_item(circle_velocities, len(circles), 2, "circle_velocities")
    cm = per_item(circle_moving, len(circles), 0, "circle_moving")
    pv = per_item(polygon_velocities, len(polys), 2, "polygon_velocities")
    pm = per_item(polygon_moving, len(polys), 0, "polygon_moving")
    pc = per_item(polygon_cruise, len(polys), 2, "polygon_cruise")
    pt = per_item(polygon_turn, len(polys), 2, "polygon_turn")
    if np.any(pt[:, 0] < 0):
        _err("polygon_turn", polygon_turn, "the delay before each turn (first column) must be >= 0 s")

    cc = np.zeros((nc, 2))
    cr = np.ones(nc)
    cvel = np.zeros((nc, 2))
    cmask = np.zeros(nc, bool)
    cmov = np.zeros(nc, bool)
    # Padding sits far away with a tiny radius so even an unmasked use could not hit it.
    cc[:] = 1e6
    cc[: len(circles)] = circles[:, :2]
    cr[: len(circles)] = circles[:, 2]
    cvel[: len(circles)] = cv
    cmask[: len(circles)] = True
    cmov[: len(circles)] = cm
    pvx = np.full((np_, nv, 2), 1e6)
    pvm = np.zeros((np_, nv), bool)
    pvel = np.zeros((np_, 2))
    pmask = np.zeros(np_, bool)
    pmov = np.zeros(np_, bool)
    for i, p in enumerate(polys):
        pvx[i, : len(p)] = p
        pvx[i, len(p) :] = p[-1]
        pvm[i, : len(p)] = True
        pmask[i] = True
    pvel[: len(polys)] = pv
    pmov[: len(polys)] = pm
    pcru = np.zeros((np_, 2))
    pcru[: len(polys)] = pc
    pturn = np.zeros((np_, 2))
    pturn[: len(polys)] = pt
    # Converted on the host and placed as one tree: ``jnp.asarray(a, float32)`` would compile
    # one small conversion program per shape, dozens of them while an env builds its pools.
    f32 = lambda a: np.asarray(a, np.float32)  # noqa: E731
    host = Obstacles(
        f32(cc), f32(cr), f32(cvel), cmask, cmov, f32(pvx), pvm, f32(pvel), pmask, pmov, f32(pcru), f32(pturn)
    )
    return jax.device_put(host)


def stack_obstacles(items: Sequence[Obstacles], trim_edges: bool = True) -> Obstacles:
    """Stack same-shaped obstacle sets along a new leading axis (e.g. a scenario pool).

    With ``trim_edges`` the result's ``edge_slots`` lists only the vertex slots some
    member uses, so unused padding is skipped by every per-edge computation.
    """
    items = [o.replace(edge_slots=None) for o in items]
    # Stacked on the host and placed once: a device-side stack of a pool of thousands of
    # sets is one program with thousands of arguments, compiled anew for every pool size.
    host = jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *items)
    stacked = jax.device_put(host)
    if not trim_edges:
        return stacked
    used = np.any(host.poly_vertex_mask & host.poly_mask[..., None], axis=0).reshape(-1)
    return stacked.replace(edge_slots=tuple(int(i) for i in np.nonzero(used)[0]) or (0,))


def squared_norm2(v):
    """|v|^2 over a trailing axis of 2, written out: XLA's CPU backend hands ``sum(v * v,
    -1)`` over such an axis to a library reduction that is several times slower than
    the two multiplies."""
    return v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1]


def points_in_polygons(point, obstacles: Obstacles):
    """Crossing-number test for one point [2]: [P] bool, inside each polygon."""
    ax, ay, bx, by, valid = obstacles.edge_components()
    px, py = point[0], point[1]
    straddle = (ay > py) != (by > py)
    denom = jnp.where(by != ay, by - ay, 1.0)
    x_cross = ax + (py - ay) * (bx - ax) / denom
    crossing = (valid & straddle & (px < x_cross)).astype(jnp.int32)
    count = jax.ops.segment_sum(crossing, obstacles.edge_polygon(), obstacles.poly_mask.shape[-1])
    return (count % 2 == 1) & obstacles.poly_mask


def point_segment_distance2(px, py, ax, ay, bx, by):
    """Squared distance from (px, py) to segments a-b, all separate x/y arrays.

    Structure-of-arrays on purpose: arrays with a trailing axis of 2 vectorise badly on
    XLA's CPU backend, and contact runs every step for every boat.
    """
    ex, ey = bx - ax, by - ay
    wx, wy = px - ax, py - ay
    L2 = ex * ex + ey * ey
    t = jnp.clip((wx * ex + wy * ey) / jnp.maximum(L2, 1e-12), 0.0, 1.0)
    dx, dy = wx - t * ex, wy - t * ey
    return dx * dx + dy * dy


def hull_clearance(pose, half_length, half_beam, obstacles: Obstacles):
    """Clearance [m] between the hull footprint and the nearest obstacle (<= 0: contact).

    The footprint is a capsule: the segment between the bow and stern circle centres
    (``half_length - half_beam`` either side of midship along the heading) swept by a
    circle of radius ``half_beam``.  So contact is of the hull, not of a point.  The
    distance between the hull axis and an edge is the smallest of the four
    endpoint-to-segment distances unless the two cross (then 0), and a midship inside a
    polygon is contact too.
    """
    x, y, psi = pose[0], pose[1], pose[2]
    h = jnp.maximum(half_length - half_beam, 0.0)
    hx, hy = h * jnp.cos(psi), h * jnp.sin(psi)
    sx, sy, fx, fy = x - hx, y - hy, x + hx, y + hy  # stern and bow circle centres
    cx, cy = obstacles.circle_center[:, 0], obstacles.circle_center[:, 1]
    dc = jnp.sqrt(point_segment_distance2(cx, cy, sx, sy, fx, fy)) - obstacles.circle_radius
    dc = jnp.min(jnp.where(obstacles.circle_mask, dc, jnp.inf))
    ax, ay, bx, by, valid = obstacles.edge_components()
    d2 = jnp.minimum(
        jnp.minimum(point_segment_distance2(fx, fy, ax, ay, bx, by), point_segment_distance2(sx, sy, ax, ay, bx, by)),
        point_segment_distance2(ax, ay, sx, sy, fx, fy),
    )  # each vertex is some edge's a
    # Proper crossing of hull axis and edge: the endpoints lie strictly on opposite sides.
    rx, ry = fx - sx, fy - sy
    o1 = rx * (ay - sy) - ry * (ax - sx)
    o2 = rx * (by - sy) - ry * (bx - sx)
    ex, ey = bx - ax, by - ay
    o3 = ex * (sy - ay) - ey * (sx - ax)
    o4 = ex * (fy - ay) - ey * (fx - ax)
    crossing = (o1 * o2 < 0) & (o3 * o4 < 0)
    d2 = jnp.where(crossing, 0.0, d2)
    de = jnp.sqrt(jnp.min(jnp.where(valid, d2, jnp.inf)))
    inside = points_in_polygons(jnp.stack([x, y]), obstacles)
    dp = jnp.where(jnp.any(inside), 0.0, de)
    return jnp.minimum(dc, dp) - half_beam


def uniform_hash(key, shape):
    """Uniform [0, 1) numbers from one draw of ``key`` and a counter hash (murmur3 fmix32).

    Much cheaper than ``jax.random.uniform`` per boat on the CPU; used for the drift of
    floating obstacles, where statistical quality beyond independence of slots and steps
    does not matter.
    """
    seed = jax.random.bits(key, (), jnp.uint32)
    x = seed + jnp.arange(int(np.prod(shape)), dtype=jnp.uint32) * jnp.uint32(0x9E3779B9)
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x85EBCA6B)
    x = x ^ (x >> 13)
    x = x * jnp.uint32(0xC2B2AE35)
    x = x ^ (x >> 16)
    return ((x >> 8).astype(jnp.float32) * (1.0 / (1 << 24))).reshape(shape)


def polygon_centres(obstacles: Obstacles):
    """The mean of each polygon's used vertices [P, 2] (m)."""
    vm = obstacles.poly_vertex_mask[..., None]
    return jnp.sum(jnp.where(vm, obstacles.poly_vertices, 0.0), axis=-2) / jnp.maximum(jnp.sum(vm, axis=-2), 1)


TARGET_TURN_RATE = 3.0 * np.pi / 180.0  # a target vessel's rate of turn in its course change [rad/s]


def turn_targets(obstacles: Obstacles, dt):
    """Advance each polygon's course change (``poly_turn``) by ``dt`` [s]: once its delay
    has run out, the hull turns rigidly about its centroid, and its cruise velocity with
    it, at :data:`TARGET_TURN_RATE` until the change is made."""
    delay, left = obstacles.poly_turn[..., 0], obstacles.poly_turn[..., 1]
    step = TARGET_TURN_RATE * dt
    dtheta = jnp.where(delay <= 0.0, jnp.clip(left, -step, step), 0.0)
    c, s = jnp.cos(dtheta), jnp.sin(dtheta)
    verts = obstacles.poly_vertices
    centre = polygon_centres(obstacles)[..., None, :]
    rel = verts - centre
    rot = lambda v, c, s: jnp.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], -1)  # noqa: E731
    cruise = obstacles.poly_cruise
    return obstacles.replace(
        poly_vertices=centre + rot(rel, c[..., None], s[..., None]),
        poly_cruise=rot(cruise, c, s),
        poly_turn=jnp.stack([jnp.maximum(delay - dt, 0.0), left - dtheta], -1),
    )


def move_obstacles(
    obstacles: Obstacles,
    drift_offset,
    drift_velocity,
    key,
    dt,
    current,
    drift_sigma,
    drift_max_speed,
    drift_radius,
    turning: bool = False,
):
    """Advance moving obstacles by ``dt`` [s].

    Moving circles drift with the current plus a bounded random walk: the random-walk
    velocity takes uniform kicks of scale ``drift_sigma`` [m/s^1.5], is clipped to
    ``drift_max_speed`` [m/s], and its displacement from home is clipped to
    ``drift_radius`` [m].  Moving polygons drift with the current, plus their own cruise
    velocity (a target vessel's course and speed; 0 for pontoons), which the target's
    course change turns first (:func:`turn_targets`) where ``turning`` (static: an env whose
    targets never yield skips it).
    ``current`` is (cx, cy) [m/s].  Returns (obstacles, drift_offset, drift_velocity); the
    reported circle velocity is the actual displacement over ``dt``.
    """
    if turning:
        obstacles = turn_targets(obstacles, dt)
    current = jnp.asarray(current)
    kick = 2.0 * uniform_hash(key, drift_velocity.shape) - 1.0
    vel = drift_velocity + drift_sigma * jnp.sqrt(dt) * jnp.sqrt(3.0) * kick
    speed = jnp.sqrt(squared_norm2(vel)[..., None] + 1e-12)
    vel = vel * jnp.minimum(1.0, drift_max_speed / speed)
    offset = drift_offset + vel * dt
    dist = jnp.sqrt(squared_norm2(offset)[..., None] + 1e-12)
    offset = offset * jnp.minimum(1.0, drift_radius / dist)
    moving = obstacles.circle_moving[..., None]
    offset = jnp.where(moving, offset, 0.0)
    vel = jnp.where(moving, vel, 0.0)
    old_center = obstacles.circle_center
    # The current's displacement accumulates in the centre itself (home + offset + current*t).
    center = jnp.where(moving, old_center - drift_offset + offset + current * dt, old_center)
    circle_velocity = (center - old_center) / dt
    pvel = jnp.where(obstacles.poly_moving[..., None], current + obstacles.poly_cruise, 0.0)
    vertices = obstacles.poly_vertices + pvel[..., None, :] * dt
    return (
        obstacles.replace(
            circle_center=center, circle_velocity=circle_velocity, poly_vertices=vertices, poly_velocity=pvel
        ),
        offset,
        vel,
    )
