"""Obstacles, contact of the hull footprint, drift, and scenario generation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from usv_jax.world import hull_clearance, make_obstacles, move_obstacles
from usv_jax.world import scenarios as S


def test_make_obstacles_pads_and_masks():
    o = make_obstacles(
        circles=[(1, 2, 3)], polygons=[[(0, 0), (1, 0), (0, 1)]], n_circles=4, n_polygons=2, max_vertices=5
    )
    assert o.circle_center.shape == (4, 2) and o.poly_vertices.shape == (2, 5, 2)
    assert o.circle_mask.tolist() == [True, False, False, False]
    assert o.poly_vertex_mask[0].tolist() == [True, True, True, False, False] and not bool(o.poly_mask[1])


@pytest.mark.parametrize(
    "kw,field",
    [
        ({"polygons": [[(0, 0), (1, 1)]]}, "polygons\\[0\\]"),
        ({"circles": [(0, 0, -1)]}, "circles"),
        ({"circles": [(0, 0, 1)], "circle_velocities": [(1, 0), (0, 1)]}, "circle_velocities"),
        ({"circles": [(0, 0, 1), (1, 1, 1)], "n_circles": 1}, "n_circles"),
        ({"polygons": [[(0, 0), (1, 0), (0, float("nan"))]]}, "polygons\\[0\\]"),
    ],
)
def test_bad_obstacles_raise_naming_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        make_obstacles(**kw)


def test_contact_is_of_the_hull_footprint_not_a_point():
    o = make_obstacles(circles=[(5.0, 0.0, 1.0)])
    # Midship 3.5 m from the circle's edge, heading at it, hull 8 m long: the bow touches.
    ahead = hull_clearance(jnp.array([0.5, 0.0, 0.0]), 4.0, 0.5, o)
    abeam = hull_clearance(jnp.array([0.5, 0.0, np.pi / 2]), 4.0, 0.5, o)
    assert float(ahead) <= 0.0 < float(abeam)
    assert float(abeam) == pytest.approx(np.hypot(4.5, 0.0) - 1.0 - 0.5, abs=1e-3)
    # Polygons: bow across an edge, and midship inside.
    sq = make_obstacles(polygons=[[(5, -5), (15, -5), (15, 5), (5, 5)]])
    assert float(hull_clearance(jnp.array([2.0, 0.0, 0.0]), 4.0, 0.5, sq)) <= 0.0
    assert float(hull_clearance(jnp.array([10.0, 0.0, 0.0]), 1.0, 0.3, sq)) <= 0.0
    # Bow circle centre at x = -1.5, edge at x = 5, minus the half beam.
    assert float(hull_clearance(jnp.array([-3.0, 0.0, 0.0]), 2.0, 0.5, sq)) == pytest.approx(6.0, abs=1e-3)


def test_drifting_floats_follow_the_current_within_a_bounded_walk():
    o = make_obstacles(circles=[(0, 0, 1), (10, 0, 1)], circle_moving=[True, False])
    current = jnp.array([0.2, 0.1])

    def body(carry, k):
        o, off, vel = carry
        return move_obstacles(o, off, vel, k, 0.5, current, 0.2, 0.3, 5.0), None

    (o2, off, _), _ = jax.jit(lambda c, ks: jax.lax.scan(body, c, ks))(
        (o, jnp.zeros((2, 2)), jnp.zeros((2, 2))), jax.random.split(jax.random.key(0), 400)
    )
    c = np.asarray(o2.circle_center)
    np.testing.assert_allclose(c[1], [10, 0])  # static stays put
    # 200 s of current moves the float by (40, 20) m, plus a random walk of at most 5 m.
    assert np.linalg.norm(c[0] - np.array([40.0, 20.0])) <= 5.0 + 1e-3
    assert np.linalg.norm(np.asarray(off[0])) > 0.1  # it did wander


FAMILIES = ["open_water", "paper_simple", "paper_complex", "random_low", "random_high"]


@pytest.mark.parametrize("name", FAMILIES)
def test_scenarios_are_feasible_with_clear_start_and_goal(name):
    for seed in range(8):
        sc = S.make_scenario(name, seed)
        assert S.path_exists(sc.circles, sc.polygons, sc.start, sc.goal, sc.area, inflate=1.0)
        clear = S.clearance_field(
            sc.circles, sc.polygons, np.array([sc.start[0], sc.goal[0]]), np.array([sc.start[1], sc.goal[1]])
        )
        assert np.all(clear > 10.0)
        if name.startswith("paper"):
            assert 180.0 <= np.linalg.norm(sc.goal - sc.start[:2]) <= 200.0
    a, b = S.make_scenario(name, 3), S.make_scenario(name, 3)
    np.testing.assert_array_equal(a.circles, b.circles)
    np.testing.assert_array_equal(a.goal, b.goal)


def test_paper_complex_has_the_benchmark_obstacle_mix():
    sc = S.make_scenario("paper_complex", 0)
    assert len(sc.circles) + len(sc.polygons) >= 24 and len(sc.polygons) >= 4
    assert sc.circle_moving.sum() >= 4 and sc.polygon_moving.any()


def test_path_exists_detects_a_blocked_route():
    wall = [[(50, -200), (60, -200), (60, 200), (50, 200)]]
    assert not S.path_exists([], wall, np.array([0, 0, 0]), np.array([100, 0]), np.array([-10, 110, -100, 100]), 1.0)


def test_eval_suites_are_held_out_and_validation_is_apart_from_test():
    for name, (family, seeds) in S.EVAL_SUITES.items():
        if name.endswith("_val"):
            assert S.VALIDATION_SEED_BASE <= min(seeds) and max(seeds) < S.EVAL_SEED_BASE
            test_family, test_seeds = S.EVAL_SUITES[name[: -len("_val")]]
            assert test_family == family and not set(seeds) & set(test_seeds)
        else:
            assert min(seeds) >= S.EVAL_SEED_BASE
            # imazu is a fixed set of 22 cases, for evaluation only: it has no validation twin
            assert f"{name}_val" in S.EVAL_SUITES or name == "imazu"
    with pytest.raises(ValueError, match="scenario"):
        S.make_scenario("atlantis", 0)


def test_colreg_families_generate_the_encounters_they_are_named_for():
    """Each target, with own ship holding its route at the speed encounters are timed for,
    is classified (usv_jax.world.colreg, an independent piece) as its family's type."""
    import jax.numpy as jnp

    from usv_jax.world import colreg

    far = colreg.ColregParams(range_max=1e4, tcpa_max=1e3)  # classify at t = 0, however far
    want = {
        "colreg_headon": {colreg.HEAD_ON},
        "colreg_crossing": {colreg.GIVE_WAY, colreg.STAND_ON},
        "colreg_overtaking": {colreg.OVERTAKING, colreg.OVERTAKEN},
        "colreg_mixed": {colreg.HEAD_ON, colreg.GIVE_WAY, colreg.STAND_ON, colreg.OVERTAKING, colreg.OVERTAKEN},
        "colreg_standon": {colreg.STAND_ON, colreg.OVERTAKEN},
        "colreg_converging": {colreg.HEAD_ON, colreg.GIVE_WAY, colreg.STAND_ON, colreg.OVERTAKING},
    }
    for family, kinds in want.items():
        seen = set()
        for seed in range(30):
            sc = S.make_scenario(family, seed)
            assert 1 <= len(sc.polygons) <= (3 if family in ("colreg_mixed", "colreg_converging") else 1)
            v_os = S.TARGET_SPEED_OS * (sc.goal - sc.start[:2]) / np.linalg.norm(sc.goal - sc.start[:2])
            for hull, v in zip(sc.polygons, sc.polygon_cruise):
                centre = np.mean(np.asarray(hull), axis=0)
                g = colreg.geometry(
                    jnp.zeros(2), 0.0, jnp.asarray(v_os), jnp.asarray(centre), np.arctan2(v[1], v[0]), jnp.asarray(v)
                )
                kind = int(colreg.classify(g, far))
                assert kind in kinds, (family, seed, colreg.ENCOUNTERS[kind])
                assert float(g["dcpa"]) < 10.0  # a risk of collision if nobody acts
                seen.add(kind)
        assert seen == kinds, family  # every type of the family occurs


def test_converging_targets_all_meet_own_ship_at_one_point_at_one_time():
    """colreg_converging is the Imazu construction drawn at random: with nobody
    manoeuvring, every target of a scenario passes own ship (holding her route at the
    speed encounters are timed for) within 3 m, at one common time."""
    from usv_jax.world import colreg

    sizes = set()
    for seed in range(40):
        sc = S.make_scenario("colreg_converging", seed)
        sizes.add(len(sc.polygons))
        v_os = S.TARGET_SPEED_OS * (sc.goal - sc.start[:2]) / np.linalg.norm(sc.goal - sc.start[:2])
        # The hull's reference point: the midpoint of its bow (vertex 0) and stern (3, 2).
        centres = np.array([(h[0] + (h[2] + h[3]) / 2) / 2 for h in map(np.asarray, sc.polygons)])
        _, dcpa = colreg.cpa(centres, sc.polygon_cruise - v_os)
        assert np.all(np.asarray(dcpa) <= 3.0 + 1e-6), (seed, dcpa)
        t = np.arange(35.0, 50.0, 0.01)[:, None, None]
        apart = np.linalg.norm(centres + (sc.polygon_cruise - v_os) * t, axis=-1)  # [time, target] [m]
        assert float(np.min(np.max(apart, axis=1))) <= 3.0 + 0.03, seed  # all within 3 m at once
        assert np.all(sc.polygon_turn[:, 2] == 0.0)  # the targets keep course, as in Imazu
    assert sizes == {1, 2, 3}


def test_target_vessels_move_are_seen_with_their_velocity_and_count_for_contact():
    import jax
    import jax.numpy as jnp

    from usv_jax import USVEnv

    # At rest, so that the rays see the target closing at its own speed.
    env = USVEnv("colreg_headon", pool_size=2, ray_velocity=True, n_rays=90, start_speed=0.0)
    _, state = env.reset_to(0)
    cruise = np.asarray(state.obstacles.poly_cruise[0])
    assert np.linalg.norm(cruise) > 0.9
    v0 = np.asarray(state.obstacles.poly_vertices[0, 0])
    step = jax.jit(env.step)
    for t in range(10):  # idle: the target comes towards the boat
        obs, state, *_ = step(jax.random.key(t), state, jnp.zeros(2))
    np.testing.assert_allclose(np.asarray(state.obstacles.poly_vertices[0, 0]), v0 + 10 * 0.5 * cruise, atol=1e-3)
    # Put the target 20 m dead ahead: the rays that hit it see it closing at its speed.
    hull = np.asarray(state.obstacles.poly_vertices[0])
    shift = np.array([state.vessel.x + 20.0, state.vessel.y]) - hull[:5].mean(axis=0)
    state = state.replace(obstacles=state.obstacles.replace(poly_vertices=jnp.asarray(hull + shift)))
    obs, state, *_ = step(jax.random.key(99), state, jnp.zeros(2))
    closing = np.asarray(obs[8 + 90 :]) * 2.0  # closing speed / design speed (2 m/s)
    assert closing.max() == pytest.approx(np.linalg.norm(cruise), rel=0.1)
    # Drive into it: contact with a target vessel ends the episode as a collision.
    for t in range(60):
        obs, state, reward, terminated, _, info = step(jax.random.key(t), state, jnp.array([1.0, 0.0]))
        if bool(info["done"]):
            break
    assert bool(info["collision"]) and bool(terminated)
