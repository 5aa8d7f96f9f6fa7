"""A 2-D lidar: rays against padded circles and polygon edges, exact minimum over all hits.

Ray i leaves the boat's origin at body angle ``angles[i] = linspace(-fov/2, +fov/2, n_rays)``
(both ends included; a single ray points straight ahead), world angle ``psi + angles[i]``.
- circle: with f = o - c and p = f - (f.d) d the perpendicular offset, disc = r^2 - |p|^2
  (the stable form of b^2 - (f.f - r^2)); a tangent ray counts as a hit (relative tolerance
  1e-6 on r^2);
- segment a-b: the ray hits when its direction lies in the wedge spanned by a - o and
  b - o (inclusive, relative tolerance 1e-6, so a ray through a shared vertex never leaks),
  at t = h / (n . d) with h the distance from o to the edge's line and n its normal; a ray
  parallel to an edge is outside that edge's wedge, so nothing is ever divided by zero;
- origin inside a circle or polygon: every ray reads 0 (and ``hit`` is true).
Distances beyond ``max_range`` read ``max_range`` with ``hit`` false.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from usv_jax import _validation as V
from usv_jax.world.obstacles import Obstacles, point_segment_distance2, points_in_polygons, squared_norm2

_OWNER = "LidarParams"
_S_EPS = 1e-6


@struct.dataclass
class LidarParams:
    """n_rays (static), fov_deg (0, 360], max_range [m] > 0."""

    n_rays: int = struct.field(pytree_node=False, default=180)
    fov_deg: float = 180.0
    max_range: float = 50.0
    # Culling (static): keep only the nearest ``max_circles`` circles and ``max_edges``
    # polygon edges.  Exact whenever no more than that many lie within ``max_range``
    # (``LidarReading.exact`` says so per scan); None scans every primitive.
    max_circles: int | None = struct.field(pytree_node=False, default=None)
    max_edges: int | None = struct.field(pytree_node=False, default=None)

    def __post_init__(self):
        if not isinstance(self.n_rays, int) or isinstance(self.n_rays, bool) or self.n_rays < 1:
            raise ValueError(f"{_OWNER}.n_rays={self.n_rays!r} is invalid: must be an integer >= 1")
        V.in_range(_OWNER, "fov_deg", self.fov_deg, 0.0, 360.0, low_open=True)
        V.positive(_OWNER, "max_range", self.max_range)
        for name in ("max_circles", "max_edges"):
            k = getattr(self, name)
            if k is not None and (not isinstance(k, int) or isinstance(k, bool) or k < 1):
                raise ValueError(f"{_OWNER}.{name}={k!r} is invalid: must be None or an integer >= 1")

    def angles(self):
        """Body-frame ray angles [rad], shape [n_rays]."""
        half = 0.5 * jnp.deg2rad(jnp.asarray(self.fov_deg, jnp.float32))
        if self.n_rays == 1:
            return jnp.zeros(1, jnp.float32)
        # A full circle has no duplicate ray: -180 and +180 deg are the same direction.
        if isinstance(self.fov_deg, (int, float)):
            return jnp.linspace(-half, half, self.n_rays, endpoint=self.fov_deg < 360.0, dtype=jnp.float32)
        closed = jnp.linspace(-half, half, self.n_rays, dtype=jnp.float32)
        open_ = jnp.linspace(-half, half, self.n_rays, endpoint=False, dtype=jnp.float32)
        return jnp.where(jnp.asarray(self.fov_deg) >= 360.0, open_, closed)


@struct.dataclass
class LidarReading:
    distance: jax.Array  # [n_rays] m
    hit: jax.Array  # [n_rays] bool
    angles: jax.Array  # [n_rays] rad, body frame
    obstacle_velocity: jax.Array  # [n_rays, 2] m/s, world frame, zero where nothing is hit
    exact: jax.Array  # [] bool: culling (if any) dropped nothing within range


# Misses are pushed out of range arithmetically: each candidate 1/t is capped by a term
# that is hugely negative off the primitive (``_BIG`` times a signed clearance), so the
# per-pair work is a few multiply-adds and two min/max.  Those are written as compare and
# select: XLA lowers ``jnp.maximum`` to LLVM's NaN-propagating ``llvm.maximum``, about five
# AVX2 instructions, against two for compare-and-blend (2.4x on a 64-deep running max).
# They do not propagate NaN; inputs are validated finite, and a NaN pose would still show
# in the rest of the observation.
_BIG = 1e8
_MASKED = 1e30  # a clearance that no real primitive reaches: padding slots never hit


def _max(a, b):
    return jnp.where(a > b, a, b)


def _min(a, b):
    return jnp.where(a < b, a, b)


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _circle_terms(origin, obstacles: Obstacles):
    """Per-circle constants: offset f = o - c, r^2, 1 / (|f|^2 - r^2) and the tangent
    tolerance (``_BIG`` 1e-6 r^2; ``-_MASKED`` for padding)."""
    fx = origin[0] - obstacles.circle_center[:, 0]
    fy = origin[1] - obstacles.circle_center[:, 1]
    r2 = obstacles.circle_radius**2
    cc = fx * fx + fy * fy - r2
    # A circle around the origin is handled by the inside test, not by rays.
    inv_cc = jnp.where(cc > 0.0, 1.0 / jnp.where(cc > 0.0, cc, 1.0), 0.0)
    return fx, fy, r2, inv_cc, jnp.where(obstacles.circle_mask, _BIG * 1e-6 * r2, -_MASKED)


def _circle_inv_t(dx, dy, fx, fy, r2, inv_cc, tol):
    """1 / entry distance along unit rays (dx, dy); <= 0 where missed.

    1 / t0 = (-b + sqrt(disc)) / (|f|^2 - r^2), with the denominator per circle, so the
    per-ray work has a square root but no division.  A circle behind the ray (b > 0) gives
    sqrt(disc) < b, hence a negative value, without a separate test.
    """
    b = dx * fx + dy * fy
    perp = dx * fy - dy * fx
    disc = r2 - perp * perp
    inv_t = (jnp.sqrt(_max(disc, 0.0)) - b) * inv_cc
    return _min(inv_t, _BIG * disc + tol)


def _edge_terms(origin, obstacles: Obstacles):
    """Per-edge constants: endpoints a, b relative to the origin, scaled by ``_BIG`` and by
    the sign of a x b (so the wedge test reads the same for either winding); the edge's
    inverse-distance gradient m = n / h, with n the unit normal of the edge's line and h
    the origin's signed distance from it, which is (e_y, -e_x) / (a x b) for e = b - a
    (the length cancels, and so does the sign); the scaled vertex tolerances (``-_MASKED``
    for padding and for edges whose line passes through the origin)."""
    ax, ay, bx, by, valid = obstacles.edge_components()
    ax, ay = ax - origin[0], ay - origin[1]
    bx, by = bx - origin[0], by - origin[1]
    ex, ey = bx - ax, by - ay
    ab = _cross(ax, ay, bx, by)
    size_e = jnp.abs(ex) + jnp.abs(ey)
    # Edges whose line passes through the origin (|h| = |a x b| / |e| tiny) have no wedge;
    # contact covers them.
    usable = valid & (size_e > 1e-9) & (jnp.abs(ab) > 1e-6 * size_e)
    inv_ab = 1.0 / jnp.where(usable, ab, 1.0)
    sign = jnp.where(ab < 0.0, -_BIG, _BIG)
    # a x d = |a| sin(angle between a and d): a tolerance proportional to |a| (L1, so no
    # square root) is an angle, ~1e-6 rad, a few float32 rounding steps.  Where the
    # boundary crosses the ray at a vertex, the two edges' tests of that vertex are exact
    # negatives of each other, so one passes and the ray never leaks; a ray grazing a
    # vertex counts as a hit only within this angle.
    tol_a = jnp.where(usable, _BIG * _S_EPS * (jnp.abs(ax) + jnp.abs(ay)), -_MASKED)
    tol_b = jnp.where(usable, _BIG * _S_EPS * (jnp.abs(bx) + jnp.abs(by)), -_MASKED)
    return sign * ax, sign * ay, sign * bx, sign * by, ey * inv_ab, -ex * inv_ab, tol_a, tol_b


def _edge_inv_t(dx, dy, ax, ay, bx, by, mx, my, tol_a, tol_b):
    """1 / hit distance when the ray lies in the wedge (a, b): (n . d) / h; <= 0 where
    missed (a x d < 0 or d x b < 0 beyond the tolerance).  Division-free per ray."""
    inv_t = dx * mx + dy * my
    return _min(inv_t, _min(_cross(ax, ay, dx, dy) + tol_a, _cross(dx, dy, bx, by) + tol_b))


def ray_distances(origin, directions, obstacles: Obstacles):
    """Dense inverse hit distances of each ray against each primitive (<= 0 where missed).

    Returns (circle [n, C], edge [n, E]) for unit ``directions`` [n, 2]; used where the
    index of the primitive hit is needed (obstacle velocity).
    """
    dx, dy = directions[:, 0:1], directions[:, 1:2]
    return (
        _circle_inv_t(dx, dy, *_circle_terms(origin, obstacles)),
        _edge_inv_t(dx, dy, *_edge_terms(origin, obstacles)),
    )


def nearest_hit(directions, circle_terms, edge_terms):
    """Largest inverse hit distance per ray, [n] (<= 0 where nothing is hit).

    Working with 1/t keeps divisions out of the [rays x primitives] loop, and the loop is
    a scan over primitives keeping a running maximum: the per-step work is elementwise on
    [rays] (or [boats, rays] under ``vmap``), which XLA's CPU backend vectorises well,
    about 4x faster than reducing a dense [rays, primitives] array.
    """
    dx, dy = directions[:, 0], directions[:, 1]

    def circles(best, q):
        return _max(best, _circle_inv_t(dx, dy, *q)), None

    def edges(best, q):
        return _max(best, _edge_inv_t(dx, dy, *q)), None

    best = jnp.zeros(dx.shape, dx.dtype)
    best, _ = jax.lax.scan(circles, best, circle_terms, unroll=True)
    best, _ = jax.lax.scan(edges, best, edge_terms, unroll=True)
    return best


def _nearest_k(terms, near, k, max_range):
    """Keep the ``k`` primitives with the smallest ``near`` distance; also report whether
    every primitive within ``max_range`` was kept."""
    if k is None or k >= near.shape[0]:
        return terms, jnp.bool_(True)
    _, idx = jax.lax.top_k(-near, k)
    kept = tuple(x[idx] for x in terms)
    return kept, jnp.sum(near <= max_range) <= k


def culled_terms(origin, obstacles: Obstacles, params: LidarParams):
    """Per-primitive constants of the primitives the scan keeps, and the exactness flag."""
    c_terms = _circle_terms(origin, obstacles)
    e_terms = _edge_terms(origin, obstacles)
    fx, fy, r2 = c_terms[:3]
    near_c = jnp.where(obstacles.circle_mask, jnp.sqrt(fx * fx + fy * fy) - jnp.sqrt(r2), jnp.inf)
    ax, ay, bx, by, _ = obstacles.edge_components()
    near_e = jnp.where(
        e_terms[-1] > 0.0, jnp.sqrt(point_segment_distance2(origin[0], origin[1], ax, ay, bx, by)), jnp.inf
    )
    c_terms, c_exact = _nearest_k(c_terms, near_c, params.max_circles, params.max_range)
    e_terms, e_exact = _nearest_k(e_terms, near_e, params.max_edges, params.max_range)
    return c_terms, e_terms, c_exact & e_exact


DEFAULT_LIDAR = LidarParams()  # 180 rays over 180 deg, 50 m (frozen, so one instance serves)


def scan(pose, obstacles: Obstacles, params: LidarParams = DEFAULT_LIDAR) -> LidarReading:
    """Scan from ``pose = [x, y, psi]`` (m, m, rad).  Pure; ``vmap`` over poses or scenes."""
    pose = jnp.asarray(pose, jnp.float32)
    angles = params.angles()
    world = pose[2] + angles
    directions = jnp.stack([jnp.cos(world), jnp.sin(world)], -1)
    circle_terms, edge_terms, exact = culled_terms(pose[:2], obstacles, params)
    inv_t = nearest_hit(directions, circle_terms, edge_terms)
    t_min = 1.0 / jnp.maximum(inv_t, 1e-9)
    # Which primitive is hit first decides the reported velocity; XLA drops this dense
    # pass when the caller does not use the velocity.
    circle_t, edge_t = ray_distances(pose[:2], directions, obstacles)
    all_t = jnp.concatenate([circle_t, edge_t], axis=1)
    velocities = jnp.concatenate([obstacles.circle_velocity, obstacles.poly_velocity[obstacles.edge_polygon()]], axis=0)
    first = jnp.argmax(all_t, axis=1)
    # Origin inside an obstacle: everything reads 0 and the velocity is that obstacle's.
    f = pose[:2] - obstacles.circle_center
    in_circle = obstacles.circle_mask & (squared_norm2(f) <= obstacles.circle_radius**2)
    in_poly = points_in_polygons(pose[:2], obstacles)
    inside = jnp.any(in_circle) | jnp.any(in_poly)
    inside_velocity = jnp.where(
        jnp.any(in_circle),
        obstacles.circle_velocity[jnp.argmax(in_circle)],
        obstacles.poly_velocity[jnp.argmax(in_poly)],
    )
    hit = (t_min <= params.max_range) | inside
    distance = jnp.where(inside, 0.0, jnp.where(hit, t_min, params.max_range))
    velocity = jnp.where(inside, inside_velocity[None, :], jnp.where(hit[:, None], velocities[first], 0.0))
    return LidarReading(distance=distance, hit=hit, angles=angles, obstacle_velocity=velocity, exact=exact)
