"""The planning COLREG pilot: own ship's response tables, and picks judged by the rules."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from usv_jax.world import colreg as C

PLANS = [(1.0, 8.0, 0.0), (0.6, 8.0, 10.0), (0.0, 8.0, 0.0, -1.0)]
# Start states of the response tables: straight running, and the end of 8 s of hard starboard.
FAMILY = [(0.0, 0.0, 0.0, np.nan), (1.0, 8.0, 0.0, np.nan)]


@pytest.fixture(scope="module")
def planner():
    from usv_jax import USVEnv
    from usv_jax.agents.colreg_planner import ColregPlanner

    env = USVEnv("colreg_crossing", pool_size=2, n_rays=4, ray_velocity=True, target_obs="ais_encounter_heading")
    return ColregPlanner.for_env(
        env,
        env.default_params,
        plans=PLANS,
        waits=(0.0, 4.0, 8.0, 16.0),
        horizon_s=60.0,
        from_present_state=True,
        start_family=FAMILY,
    )


class _Compiled:
    """The planner's ``act``, ``score`` and ``pick``, compiled once for the module: its
    search over every candidate runs slowly op by op."""

    def __init__(self, planner):
        self.planner = planner
        self.act, self.score, self.pick = (jax.jit(f) for f in (planner.act, planner.score, planner.pick))

    def __getattr__(self, name):  # everything else is the planner's own
        return getattr(self.planner, name)


@pytest.fixture(scope="module")
def compiled(planner):
    return _Compiled(planner)


def _obs(planner, goal_deg=0.0, target=None, kind=C.NONE):
    """An ego observation of own ship at her design speed, the goal 100 m off at
    ``goal_deg``, with one target ``(x ahead, y to starboard, vx, vy)`` [m, m/s relative]
    latched as ``kind`` at her present heading."""
    obs = np.zeros(planner.offset + planner.n_targets * planner.block, np.float32)
    obs[:8] = [0.5, np.cos(np.radians(goal_deg)), np.sin(np.radians(goal_deg)), 1.0, 0.0, 0.0, 0.7, 0.0]
    if target is not None:
        x, y, vx, vy = target
        r, u0 = planner.range_max, planner.u0
        obs[planner.offset : planner.offset + 7] = [1.0, x / r, y / r, vx / u0, vy / u0, 1.0, 0.0]
        if kind != C.NONE:
            obs[planner.offset + 7 + kind - 1] = 1.0
    return jnp.asarray(obs)


def test_the_response_tables_run_straight_turn_to_starboard_and_slow_down(planner):
    from usv_jax.agents.colreg_planner import GOAL_BEARINGS

    seek, table = np.asarray(planner.seek)[0], np.asarray(planner.table)[0]  # the one start: straight running
    u0 = seek[0, 0, 0, 3]
    ahead = seek[-1, GOAL_BEARINGS.index(0.0)]
    assert np.abs(ahead[:, 1]).max() < 0.5 and np.abs(ahead[:, 2]).max() < 0.01  # goal dead ahead: straight
    assert ahead[-1, 0] == pytest.approx(u0 * 60.0, rel=0.05)
    hard, _, astern = table[-1]
    assert hard[8, 2] > np.radians(15.0) and hard[8, 1] > 0.0  # full starboard rudder for 8 s
    assert astern[8, 3] < 0.8 * u0 and abs(astern[8, 2]) < 0.01  # full astern, rudder amidships


def test_the_planner_gives_way_to_starboard_now_and_stands_on_for_a_target_passing_ahead(compiled):
    planner = compiled
    n_plans = len(PLANS)
    # No target, goal 20 deg to starboard: steer for it at the cruise propeller, no plan.
    carry, action = planner.act(None, planner.init_carry(1), _obs(planner, 20.0)[None], jnp.array([True]))
    assert (
        int(carry.mode[0]) == 0 and float(action[0, 1]) > 0.5 and float(action[0, 0]) == pytest.approx(planner.cruise)
    )
    # Crossing from starboard on a collision course (they meet in 30 s): holding on is
    # predicted unsafe and, with no apparent turn, against Rule 16; the pick is a starboard
    # turn predicted safe and compliant, and once the target is 30 m off it starts now.
    for r in (60.0, 30.0):
        give_way = _obs(planner, 0.0, (r, r, -2.0, -2.0), C.GIVE_WAY)
        unsafe, broken, _, _ = planner.score(give_way)
        assert float(unsafe[-1]) > 0 and int(broken[-1]) == 1
        best, now = planner.pick(give_way)
        assert int(best) < len(unsafe) - 1 and float(planner.plans[int(best) % n_plans, 0]) > 0.0
        assert float(unsafe[best]) == 0 and int(broken[best]) == 0
    assert bool(now)
    carry, action = planner.act(None, planner.init_carry(1), give_way[None], jnp.array([True]))
    assert int(carry.mode[0]) == 1 and float(action[0, 1]) > 0.5
    # Crossing from port, passing 30 m ahead: holding on is safe and compliant (Rule 17),
    # and any turn now breaks the course held: she holds on.
    stand_on = _obs(planner, 0.0, (60.0, -30.0, -2.0, 2.0), C.STAND_ON)
    unsafe, broken, _, _ = planner.score(stand_on)
    assert float(unsafe[-1]) == 0 and int(broken[-1]) == 0
    assert np.all(np.asarray(broken[:n_plans]) == 1)  # every plan started now
    best, now = planner.pick(stand_on)
    assert not bool(now)
    carry, action = planner.act(None, planner.init_carry(1), stand_on[None], jnp.array([True]))
    assert int(carry.mode[0]) == 0 and abs(float(action[0, 1])) < 0.05


def test_the_planner_steers_for_a_goal_astern_and_stops_counting_at_the_goal(compiled):
    from usv_jax.agents.colreg_planner import GOAL_BEARINGS

    planner = compiled

    # The goal 150 deg to starboard: the seek table for it turns her round to starboard,
    # and with nothing in sight she steers for it without a plan.
    round_ = np.asarray(planner.seek)[0, 1, GOAL_BEARINGS.index(150.0)]
    assert np.degrees(round_[-1, 2]) > 120.0
    carry, action = planner.act(None, planner.init_carry(1), _obs(planner, 150.0)[None], jnp.array([True]))
    assert int(carry.mode[0]) == 0 and float(action[0, 1]) > 0.9
    # A target meeting her head-on 30 m ahead in 15 s: unsafe if the goal is 100 m off, not
    # if she reaches a goal 20 m off first (the episode ends there).
    head_on = (60.0, 0.0, -4.0, 0.0)
    far = _obs(planner, 0.0, head_on, C.HEAD_ON)
    near = far.at[0].set(far[0] * 0.2)
    assert float(planner.score(far)[0][-1]) > 0
    unsafe, _, short, _ = planner.score(near)
    assert float(unsafe[-1]) == 0 and float(short[-1]) == 0


def test_a_stand_on_vessel_defers_a_turn_that_breaks_rule_17_while_a_later_one_is_as_safe(compiled):
    import copy

    planner = compiled

    # A target from the port bow on a collision course, 85 m off (they meet in 30 s):
    # holding on is predicted unsafe, every turn before the extremis range breaks Rule 17,
    # and one 4 s later is as safe as one now: she holds on and looks again.  Without
    # defer_breaking she turns now.
    stand_on = _obs(planner, 0.0, (60.0, -60.0, -2.0, 2.0), C.STAND_ON)
    unsafe, broken, _, _ = planner.score(stand_on)
    assert float(unsafe[-1]) > 0 and int(broken[-1]) == 0
    best, now = planner.pick(stand_on)
    assert float(unsafe[best]) == 0 and int(broken[best]) == 1 and not bool(now)
    eager = copy.copy(planner.planner)
    eager.defer_breaking = False
    assert bool(_Compiled(eager).pick(stand_on)[1])


def test_bad_planner_settings_name_the_field(planner):
    from usv_jax import USVEnv
    from usv_jax.agents.colreg_planner import ColregPlanner

    with pytest.raises(
        ValueError,
        match=r"ColregPlanner needs env obs_mode='ego' and target_obs of "
        r"\('ais_encounter_heading', 'ais_encounter_heading_cpa', 'ais_encounter_heading_cpa_extremis'\)",
    ):
        env = USVEnv("colreg_crossing", pool_size=2, n_rays=4, target_obs="ais")
        ColregPlanner.for_env(env, env.default_params)
    layout = (4, True, 2, 120.0, 2.0, 4.0, 0.5, C.ColregParams(), planner.seek[:1], planner.table[:1], PLANS, 1.0)
    with pytest.raises(ValueError, match=r"ColregPlanner.waits=\(0.5,\) is invalid"):
        ColregPlanner(*layout, (0.5,))
    with pytest.raises(ValueError, match=r"ColregPlanner.margin_m=-1.0 is invalid"):
        ColregPlanner(*layout, (0.0,), margin_m=-1.0)
    with pytest.raises(ValueError, match=r"ColregPlanner.steering='wheel' is invalid: choose one of"):
        ColregPlanner(*layout, (0.0,), steering="wheel")
    with pytest.raises(ValueError, match=r"ColregPlanner.target_obs='ais' is invalid: choose one of"):
        ColregPlanner(*layout, (0.0,), target_obs="ais")
    both = (*layout[:8], planner.seek, planner.table, *layout[10:])
    with pytest.raises(
        ValueError, match=r"ColregPlanner.start_features and seek_features are required with tables from 2"
    ):
        ColregPlanner(*both, (0.0,))


def test_without_commit_the_planner_plans_afresh_every_step(compiled):
    import copy

    planner = compiled

    # Giving way 30 m off: the pick starts now, and the committing planner then sails its
    # plan whatever it sees next (here: the target gone); the receding one acts on what
    # it sees, as a fresh planner would.
    give_way = _obs(planner, 0.0, (30.0, 30.0, -2.0, -2.0), C.GIVE_WAY)
    clear = _obs(planner, 0.0)
    receding = copy.copy(planner.planner)
    receding.commit = False
    receding = _Compiled(receding)
    first = jnp.array([True])
    for p in (planner, receding):
        carry, action = p.act(None, p.init_carry(1), give_way[None], first)
        assert float(action[0, 1]) > 0.5  # the turn to starboard begins
        carry, action = p.act(None, carry, clear[None], jnp.array([False]))
        _, fresh = p.act(None, p.init_carry(1), clear[None], first)
        if p is planner:
            assert float(action[0, 1]) > 0.5 and abs(float(fresh[0, 1])) < 0.05  # still turning
        else:
            np.testing.assert_array_equal(np.asarray(action), np.asarray(fresh))


def test_tables_from_the_present_state_predict_the_rest_of_a_turn(planner):
    from usv_jax import USVEnv
    from usv_jax.agents import colreg_planner as CP

    env = USVEnv("colreg_crossing", pool_size=2, n_rays=4, ray_velocity=True, target_obs="ais_encounter_heading")
    p = env.default_params
    starts = CP.start_states(p.vessel, p.dt, p.substeps, env.start_speed, env.start_rps, FAMILY)
    np.testing.assert_allclose(starts[0], [env.start_speed, 0.0, 0.0, env.start_rps, 0.0], atol=1e-6)
    assert starts[1, 2] > 0.1 and starts[1, 0] < 0.9 * env.start_speed  # turning to starboard, slowed
    np.testing.assert_allclose(planner.start_features[1], starts[1] / CP.state_scale(p.vessel), rtol=1e-5)
    layout = (4, True, 2, 120.0, 2.0, 4.0, 0.5, C.ColregParams())
    straight_only = CP.ColregPlanner(*layout, planner.seek[:1], planner.table[:1], PLANS, 1.0, (0.0, 4.0, 8.0, 16.0))
    straight = _obs(planner, 0.0)
    turning = straight.at[3:8].set(jnp.asarray(planner.start_features[1]))
    # Mid-turn, goal dead ahead: the straight-running tables predict her running straight;
    # those from the present state predict the turn going on before she steers back.
    # (The candidate that never manoeuvres, over 40 s: the goal, 100 m off, is reached
    # after ~50 s.)
    for who, obs, turns in ((planner, straight, False), (planner, turning, True), (straight_only, turning, False)):
        heading = np.degrees(np.asarray(who.candidates(obs)[0][-1])[:40, 2])
        assert heading.max() > 10.0 if turns else np.abs(heading).max() < 0.5
    # A plan begun after a wait starts from where the wait leaves her: from straight
    # running with the goal ahead, straight running; mid-turn, at first the turn.
    ahead = CP.GOAL_BEARINGS.index(0.0)
    assert np.all(np.asarray(planner.after_wait[0, -1, ahead]) == 0)
    assert int(planner.after_wait[1, -1, ahead, 0]) == 1


def test_a_course_steering_planner_sails_the_rudder_planners_track(planner):
    import copy

    import jax

    from usv_jax import USVEnv

    # The same planner giving set courses, in an env whose autopilot turns them into the
    # rudder: the same commands, so the same track (while the course stays within the
    # course action's 90 deg of the goal's bearing), and its labels are courses.
    course = copy.copy(planner)
    course.steering = "course"
    tracks, actions = {}, {}
    for who, steering in ((planner, "rudder"), (course, "course")):
        env = USVEnv(
            "colreg_crossing",
            pool_size=2,
            n_rays=4,
            ray_velocity=True,
            target_obs="ais_encounter_heading",
            steering=steering,
        )
        p = env.default_params
        act, step = jax.jit(who.act), jax.jit(env.step_batch)
        obs, state = jax.vmap(env.reset_to, in_axes=(0, None))(jnp.arange(2), p)
        carry, reset, rec, acts = who.init_carry(2), jnp.ones((2,), bool), [], []
        for t in range(45):
            carry, a = act(None, carry, obs, reset, state)
            obs, state, _, _, _, info = step(jax.random.key(t), state, a, p)
            reset = info["done"]
            rec.append(np.stack([state.vessel.x, state.vessel.y, state.vessel.psi, state.vessel.delta], -1))
            acts.append(np.asarray(a))
        tracks[steering], actions[steering] = np.stack(rec), np.stack(acts)
    assert np.abs(actions["rudder"][:, :, 1]).max() > 0.5  # a turn was sailed (not only the goal held)
    assert np.abs(actions["course"][:, :, 1]).max() < 1.0  # ... within the course action's range
    np.testing.assert_allclose(tracks["course"], tracks["rudder"], atol=2e-3)
    assert not np.allclose(actions["course"][:, :, 1], actions["rudder"][:, :, 1], atol=0.05)


class _ConstantTeacher:
    """A base teacher labelling every boat (0.5, -0.5)."""

    def init_carry(self, n):
        return jnp.zeros((n,))

    def act(self, params, carry, obs, reset, env_state=None):
        return carry, jnp.tile(jnp.array([[0.5, -0.5]]), (obs.shape[0], 1))


def test_near_a_target_the_planner_labels_the_nearest_boats_and_the_others_that_near_get_none(planner):
    import copy

    from usv_jax.agents.near_target_teacher import NearTargetPlanner

    receding = copy.copy(planner)
    receding.commit = False
    # Boats with a give-way target 10 m, 20 m and 30 m off their starboard bow, and one in open water.
    obs = jnp.stack(
        [_obs(planner, 0.0, (d / 2**0.5, d / 2**0.5, -2.0, -2.0), C.GIVE_WAY) for d in (20.0, 10.0, 30.0)]
        + [_obs(planner, 0.0)]
    )
    reset = jnp.ones((4,), bool)

    def labels(teacher, carry):  # compiled: the planner's search runs slowly op by op
        return jax.jit(teacher.act, static_argnums=0)(None, carry, obs, reset)

    _, planned = labels(receding, receding.init_carry(4))
    base = np.tile([0.5, -0.5], (4, 1))
    # Two boats labelled within 25 m: the two nearest, by the planner; the rest by the base.
    _, label = labels(NearTargetPlanner(_ConstantTeacher(), receding, 2, 25.0), jnp.zeros(4))
    np.testing.assert_allclose(np.asarray(label), np.concatenate([planned[:2], base[2:]]), atol=1e-6)
    assert float(planned[1, 1]) > 0.5  # the planner turns to starboard there, unlike the base
    # One boat labelled within 40 m: the nearest; the other two that near get no label.
    _, label = labels(NearTargetPlanner(_ConstantTeacher(), receding, 1, 40.0), jnp.zeros(4))
    label = np.asarray(label)
    np.testing.assert_allclose(label[1], planned[1], atol=1e-6)
    assert np.isnan(label[[0, 2]]).all()
    np.testing.assert_array_equal(label[3], base[3])
    # Drawn at random: one of the three near boats each step, a different one over steps.
    teacher = NearTargetPlanner(_ConstantTeacher(), receding, 1, 40.0, pick="random")
    act = jax.jit(teacher.act, static_argnums=0)
    carry, chosen = teacher.init_carry(4), set()
    for _ in range(12):
        carry, label = act(None, carry, obs, reset)
        label = np.asarray(label)
        (i,) = np.flatnonzero(~np.isnan(label[:3, 0]))
        np.testing.assert_allclose(label[i], planned[i], atol=1e-6)
        np.testing.assert_array_equal(label[3], base[3])
        chosen.add(int(i))
    assert chosen == {0, 1, 2}
    with pytest.raises(ValueError, match="commit=False"):
        NearTargetPlanner(_ConstantTeacher(), planner, 1, 40.0)
    with pytest.raises(ValueError, match="pick='farthest' is invalid"):
        NearTargetPlanner(_ConstantTeacher(), receding, 1, 40.0, pick="farthest")
