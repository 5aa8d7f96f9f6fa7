"""Lidar against an independent float64 numpy reference, plus edge cases."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from usv_jax.sensors import lidar
from usv_jax.world import make_obstacles, stack_obstacles

PARAMS = lidar.LidarParams()


def reference_scan(pose, circles, polygons, n_rays=180, fov_deg=180.0, max_range=50.0):
    """float64, per ray and per primitive, written independently of the JAX code:
    circles by the quadratic |o + t d - c|^2 = r^2, edges by solving the 2x2 system
    o + t d = a + s (b - a) with Cramer's rule, inside by the winding number."""
    x, y, psi = map(float, pose)
    o = np.array([x, y])
    if _inside(o, circles, polygons):
        return np.zeros(n_rays)
    angles = np.linspace(-np.deg2rad(fov_deg) / 2, np.deg2rad(fov_deg) / 2, n_rays)
    d = np.stack([np.cos(psi + angles), np.sin(psi + angles)], -1)  # [n, 2]
    best = np.full(n_rays, np.inf)
    for cx, cy, r in circles:
        f = o - (cx, cy)
        B = 2 * d @ f
        C = f @ f - r * r
        disc = B * B - 4 * C
        t = (-B - np.sqrt(np.maximum(disc, 0))) / 2
        best = np.where((disc >= 0) & (t >= 0), np.minimum(best, t), best)
    for poly in polygons:
        poly = np.asarray(poly, float)
        for k in range(len(poly)):
            p0, p1 = poly[k], poly[(k + 1) % len(poly)]
            # Cramer's rule on [d, p0 - p1] [t, s]^T = p0 - o, for all rays at once.
            e, w = p0 - p1, p0 - o
            det = d[:, 0] * e[1] - d[:, 1] * e[0]
            ok = np.abs(det) > 1e-12
            safe = np.where(ok, det, 1.0)
            t = (w[0] * e[1] - w[1] * e[0]) / safe
            s = (d[:, 0] * w[1] - d[:, 1] * w[0]) / safe
            hit = ok & (t >= 0) & (s >= -1e-9) & (s <= 1 + 1e-9)
            best = np.where(hit, np.minimum(best, t), best)
    return np.minimum(best, max_range)


def _inside(o, circles, polygons):
    for cx, cy, r in circles:
        if np.hypot(o[0] - cx, o[1] - cy) <= r:
            return True
    for poly in polygons:
        v = np.asarray(poly, float) - o
        ang = np.arctan2(v[:, 1], v[:, 0])
        winding = np.sum(np.angle(np.exp(1j * (np.roll(ang, -1) - ang))))
        if abs(winding) > np.pi:
            return True
    return False


def _random_scene(rng, n_circles=6, n_polygons=3, max_vertices=7):
    circles = [
        (rng.uniform(-35, 35), rng.uniform(-35, 35), rng.uniform(0.5, 6)) for _ in range(rng.integers(0, n_circles + 1))
    ]
    polygons = []
    for _ in range(rng.integers(0, n_polygons + 1)):
        c = rng.uniform(-35, 35, 2)
        k = rng.integers(3, max_vertices + 1)
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(2, 10, k)
        polygons.append([(c[0] + r * np.cos(a), c[1] + r * np.sin(a)) for a, r in zip(ang, rad)])
    pose = np.array([rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-np.pi, np.pi)])
    return pose, circles, polygons


def _scene_batch(seed, count):
    """``count`` random scenes as (scenes, poses [count, 3], stacked obstacles)."""
    rng = np.random.default_rng(seed)
    scenes = [_random_scene(rng) for _ in range(count)]
    obstacles = stack_obstacles(
        [make_obstacles(circles=c, polygons=p, n_circles=6, n_polygons=3, max_vertices=7) for _, c, p in scenes],
        trim_edges=False,
    )
    return scenes, jnp.asarray(np.stack([s[0] for s in scenes]), jnp.float32), obstacles


@pytest.fixture(scope="module")
def batched_scan():
    return jax.jit(jax.vmap(lambda p, o: lidar.scan(p, o, PARAMS)))


# Seed 1 holds a ray that grazes a polygon vertex 0.13 mm (4e-6 rad) off at 32 m: a wedge
# tolerance that scaled with the edge's length as well once read that ray as a hit.
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_float64_reference_on_500_random_scenes(batched_scan, seed):
    scenes, poses, obstacles = _scene_batch(seed=seed, count=500)
    got = np.asarray(batched_scan(poses, obstacles).distance, np.float64)
    want = np.stack([reference_scan(np.asarray(poses[i], np.float64), c, p) for i, (_, c, p) in enumerate(scenes)])
    err = np.abs(got - want)
    assert err.max() <= 1e-3, f"max error {err.max():.2e} m in scene {np.unravel_index(err.argmax(), err.shape)}"
    # The scenes are not trivial: many rays hit, some scenes start inside an obstacle.
    assert np.mean(want < 50.0) > 0.15
    assert np.any(np.all(want == 0.0, axis=1))


def _one(pose, **kw):
    obs = make_obstacles(**kw)
    return lidar.scan(jnp.asarray(pose, jnp.float32), obs, PARAMS)


def test_ray_geometry_and_defaults():
    r = _one([0, 0, 0], circles=[(20, 0, 2)])
    assert r.distance.shape == (180,) and r.hit.shape == (180,) and r.obstacle_velocity.shape == (180, 2)
    np.testing.assert_allclose(r.angles, np.linspace(-np.pi / 2, np.pi / 2, 180), atol=1e-6)
    # The rays nearest the bow are at +-0.503 deg: the circle's near side is 18.007 m away.
    assert float(r.distance.min()) == pytest.approx(18.0069, abs=1e-3)
    assert not bool(r.hit[0]) and float(r.distance[0]) == 50.0  # max_range where nothing is hit


def test_tangent_ray_hits():
    # The centre ray (one ray exactly ahead needs an odd count) grazes a circle of radius 3.
    p = lidar.LidarParams(n_rays=181)
    r = lidar.scan(jnp.array([0.0, 0.0, 0.0]), make_obstacles(circles=[(20.0, 3.0, 3.0)]), p)
    assert bool(r.hit[90]) and float(r.distance[90]) == pytest.approx(20.0, abs=0.05)


def test_ray_through_a_shared_vertex_does_not_leak():
    # A diamond whose left vertex lies exactly on the centre ray.
    p = lidar.LidarParams(n_rays=181)
    diamond = [(20.0, 0.0), (25.0, 5.0), (30.0, 0.0), (25.0, -5.0)]
    r = lidar.scan(jnp.array([0.0, 0.0, 0.0]), make_obstacles(polygons=[diamond]), p)
    assert bool(r.hit[90]) and float(r.distance[90]) == pytest.approx(20.0, abs=1e-3)


def test_edge_parallel_to_the_ray():
    # The centre ray runs along the line of the square's bottom edge: it meets the corner.
    p = lidar.LidarParams(n_rays=181)
    square = [(20.0, 0.0), (30.0, 0.0), (30.0, 10.0), (20.0, 10.0)]
    r = lidar.scan(jnp.array([0.0, 0.0, 0.0]), make_obstacles(polygons=[square]), p)
    assert np.all(np.isfinite(np.asarray(r.distance)))
    assert bool(r.hit[90]) and float(r.distance[90]) == pytest.approx(20.0, abs=1e-3)


def test_obstacle_beyond_range_is_not_seen():
    r = _one([0, 0, 0], circles=[(60, 0, 5)], polygons=[[(80, -5), (90, -5), (90, 5)]])
    assert not bool(r.hit.any()) and np.all(np.asarray(r.distance) == 50.0)
    assert np.all(np.asarray(r.obstacle_velocity) == 0.0)


def test_origin_inside_gives_zero_and_obstacle_velocity():
    r = _one([1, 1, 0.3], circles=[(0, 0, 3)], circle_velocities=[(0.2, -0.1)])
    assert np.all(np.asarray(r.distance) == 0.0) and bool(r.hit.all())
    np.testing.assert_allclose(np.asarray(r.obstacle_velocity), np.tile([0.2, -0.1], (180, 1)), atol=1e-6)
    r = _one([5, 5, 0.0], polygons=[[(0, 0), (10, 0), (10, 10), (0, 10)]])
    assert np.all(np.asarray(r.distance) == 0.0)


def test_per_ray_velocity_is_that_of_the_obstacle_hit():
    r = _one(
        [0, 0, 0],
        circles=[(20, -10, 3), (20, 10, 3)],
        circle_velocities=[(1, 0), (0, 2)],
        polygons=[[(40, -5), (45, -5), (45, 5), (40, 5)]],
        polygon_velocities=[(0.5, 0.5)],
    )
    ang = np.asarray(r.angles)
    d = np.asarray(r.distance)
    v = np.asarray(r.obstacle_velocity)
    left = np.argmin(np.where(ang < 0, d, 99))
    right = np.argmin(np.where(ang > 0, d, 99))
    centre = np.argmin(np.abs(ang))
    np.testing.assert_allclose(v[left], [1, 0])
    np.testing.assert_allclose(v[right], [0, 2])
    np.testing.assert_allclose(v[centre], [0.5, 0.5])


def test_culling_is_exact_when_few_primitives_are_in_range(batched_scan):
    scenes, poses, obstacles = _scene_batch(seed=1, count=64)
    culled = lidar.LidarParams(max_circles=3, max_edges=8)
    got = jax.jit(jax.vmap(lambda p, o: lidar.scan(p, o, culled)))(poses, obstacles)
    full = batched_scan(poses, obstacles)
    exact = np.asarray(got.exact)
    assert exact.any() and not exact.all()  # both cases occur
    np.testing.assert_allclose(np.asarray(got.distance)[exact], np.asarray(full.distance)[exact], atol=1e-5)


@pytest.mark.parametrize(
    "kw,field",
    [
        ({"n_rays": 0}, "n_rays"),
        ({"fov_deg": 0.0}, "fov_deg"),
        ({"fov_deg": 400.0}, "fov_deg"),
        ({"max_range": -1.0}, "max_range"),
        ({"max_range": float("nan")}, "max_range"),
        ({"max_edges": 0}, "max_edges"),
    ],
)
def test_bad_lidar_params_raise(kw, field):
    with pytest.raises(ValueError, match=field):
        lidar.LidarParams(**kw)
