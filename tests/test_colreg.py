"""Rules of the road on hand-built geometries: CPA/TCPA, one encounter type per rule, and
each compliance check both met and violated.  Own ship (OS) starts at the origin heading
+x (psi 0) at 2 m/s; +y is its starboard side."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from usv_jax.world import colreg as C

P = C.ColregParams()
V_OS = 2.0


def _encounter(p_ts, psi_ts, speed_ts):
    p_os, v_os = jnp.zeros(2), jnp.array([V_OS, 0.0])
    v_ts = speed_ts * jnp.array([np.cos(psi_ts), np.sin(psi_ts)])
    return C.geometry(p_os, 0.0, v_os, jnp.asarray(p_ts, jnp.float32), psi_ts, v_ts)


def test_cpa_of_a_crossing_and_of_parallel_ships():
    tcpa, dcpa = C.cpa(jnp.array([40.0, 30.0]), jnp.array([-2.0, 0.0]))  # passes 30 m abeam after 20 s
    assert float(tcpa) == pytest.approx(20.0) and float(dcpa) == pytest.approx(30.0)
    tcpa, dcpa = C.cpa(jnp.array([10.0, 5.0]), jnp.zeros(2))  # same speed, same course
    assert float(tcpa) == 0.0 and float(dcpa) == pytest.approx(np.hypot(10, 5))
    grad = jax.grad(lambda v: C.cpa(jnp.array([10.0, 5.0]), v)[1])(jnp.zeros(2))
    assert np.all(np.isfinite(np.asarray(grad)))
    # cpa_ahead: the same ahead of the CPA; once it is behind, the range (it only opens).
    assert [float(x) for x in C.cpa_ahead(jnp.array([40.0, 30.0]), jnp.array([-2.0, 0.0]))] == pytest.approx([20, 30])
    tcpa, dcpa = C.cpa_ahead(jnp.array([-40.0, 30.0]), jnp.array([-2.0, 0.0]))  # passed abeam 20 s ago
    assert float(tcpa) == pytest.approx(-20.0) and float(dcpa) == pytest.approx(50.0)


@pytest.mark.parametrize(
    "name, p_ts, psi_ts, speed_ts, want",
    [
        # Equal speeds, meeting 50 m ahead of the OS in 25 s (the Imazu construction).
        ("head-on (Rule 14)", (100.0, 0.0), np.pi, 2.0, C.HEAD_ON),
        ("crossing from starboard: OS gives way (Rule 15)", (50.0, 50.0), -np.pi / 2, 2.0, C.GIVE_WAY),
        ("crossing from port: OS stands on (Rules 15, 17)", (50.0, -50.0), np.pi / 2, 2.0, C.STAND_ON),
        ("OS overtakes a slower ship ahead (Rule 13)", (30.0, 0.0), 0.0, 1.0, C.OVERTAKING),
        ("OS is overtaken from astern (Rule 13, stands on)", (-30.0, 0.0), 0.0, 3.0, C.OVERTAKEN),
        ("diverging: no risk", (50.0, 50.0), np.pi / 2, 2.0, C.NONE),
        ("head-on but out of range", (300.0, 0.0), np.pi, 2.0, C.NONE),
        ("head-on courses that pass 40 m apart", (100.0, 40.0), np.pi, 2.0, C.NONE),
    ],
)
def test_each_rule_gets_its_encounter_type(name, p_ts, psi_ts, speed_ts, want):
    got = int(C.classify(_encounter(p_ts, psi_ts, speed_ts), P))
    assert got == want, f"{name}: {C.ENCOUNTERS[got]}, expected {C.ENCOUNTERS[want]}"


def test_bearings_are_signed_starboard_positive():
    g = _encounter((50.0, 50.0), -np.pi / 2, 2.0)
    assert float(g["beta"]) == pytest.approx(np.pi / 4) and float(g["alpha"]) == pytest.approx(-np.pi / 4)
    assert float(g["tcpa"]) == pytest.approx(25.0) and float(g["dcpa"]) == pytest.approx(0.0, abs=1e-4)


def test_the_type_is_latched_at_entry():
    assert C.encounter_type([C.NONE, C.NONE, C.HEAD_ON, C.NONE, C.GIVE_WAY]) == C.HEAD_ON
    assert C.encounter_type([C.NONE] * 4) == C.NONE
    # In the env the latch holds a type until the target is past: CPA behind and abaft the beam.
    prev = jnp.array([C.HEAD_ON, C.NONE, C.GIVE_WAY, C.STAND_ON, C.OVERTAKEN])
    now = jnp.array([C.NONE, C.STAND_ON, C.NONE, C.NONE, C.NONE])
    g = {"tcpa": jnp.array([5.0, 5.0, -1.0, -1.0, -1.0]), "beta": jnp.array([0.1, -0.5, 2.0, -0.8, 0.3])}
    # The fourth: CPA "now" but the target still forward of the beam (own ship turned away
    # early); the fifth: a ship that overtook own ship is past once ahead and opening.
    np.testing.assert_array_equal(
        C.latch(prev, now, C.passed(g, prev)), [C.HEAD_ON, C.STAND_ON, C.NONE, C.STAND_ON, C.NONE]
    )


def _track(turn_deg_at, steps=40, speed=2.0, speed_change_at=None):
    """Own ship's heading per step: 0, then ``turn_deg_at[k]`` degrees from step k on."""
    psi, v = np.zeros(steps), np.full(steps, speed)
    for k, deg in sorted(turn_deg_at.items()):
        psi[k:] = np.deg2rad(deg)
    if speed_change_at is not None:
        v[speed_change_at:] = 0.5 * speed
    return psi, v


# The range to the target: closing from 100 m to its minimum at step 30, then opening.
CLOSE = np.abs(np.linspace(100.0, -33.3, 40)) + 15.0
NEAR_MISS = np.abs(np.linspace(100.0, -33.3, 40)) + 4.0


@pytest.mark.parametrize("kind", [C.HEAD_ON, C.GIVE_WAY])
def test_give_way_and_head_on_need_an_apparent_starboard_turn(kind):
    verdict = lambda turns, ranges=CLOSE: C.compliance(kind, *_track(turns), ranges, 2, P)  # noqa: E731
    assert verdict({5: 30.0})["compliant"] and verdict({5: 30.0})["violation"] == ""
    assert verdict({5: -30.0})["violation"] == "port_turn_first"
    assert verdict({5: 5.0})["violation"] == "no_apparent_turn"  # a nudge nobody sees (Rule 8)
    # starboard first, then swings to port before the CPA
    assert verdict({5: 30.0, 12: -20.0})["violation"] == "port_swing"
    out = verdict({5: 30.0}, NEAR_MISS)  # the right turn, too close: a near miss
    assert not out["safe"] and not out["compliant"] and out["min_distance"] < P.safe_distance
    assert out["violation"] == "unsafe"


@pytest.mark.parametrize("kind", [C.STAND_ON, C.OVERTAKEN])
def test_stand_on_keeps_course_and_speed_until_action_is_required(kind):
    # The range falls below extremis_range (25 m) at step 27.
    assert int(np.argmax(CLOSE < P.extremis_range)) == 27
    psi, v = _track({})
    assert C.compliance(kind, psi, v, CLOSE, 2, P)["compliant"]
    psi, v = _track({28: 40.0})  # acts once in extremis (Rule 17(b)), to starboard
    assert C.compliance(kind, psi, v, CLOSE, 2, P)["compliant"]
    psi, v = _track({8: 30.0})  # turns away early: the give-way ship is left guessing
    assert C.compliance(kind, psi, v, CLOSE, 2, P)["violation"] == "course_not_held"
    psi, v = _track({}, speed_change_at=8)  # slows down early
    assert C.compliance(kind, psi, v, CLOSE, 2, P)["violation"] == "speed_not_held"


def test_a_crossing_stand_on_vessel_never_turns_to_port_for_a_ship_on_her_port_side():
    psi, v = _track({28: -40.0})  # in extremis, but to port (Rule 17(c))
    assert C.compliance(C.STAND_ON, psi, v, CLOSE, 2, P)["violation"] == "port_turn_in_extremis"
    assert C.compliance(C.OVERTAKEN, psi, v, CLOSE, 2, P)["compliant"]  # 17(c) is for crossings


def test_overtaking_ship_keeps_clear_either_side():
    for turn in (30.0, -30.0):
        psi, v = _track({5: turn})
        assert C.compliance(C.OVERTAKING, psi, v, CLOSE, 2, P)["compliant"]
    assert not C.compliance(C.OVERTAKING, psi, v, NEAR_MISS, 2, P)["compliant"]


@pytest.mark.parametrize(
    "kind, turns, slows, ranges",
    [
        (C.HEAD_ON, {5: 30.0}, False, CLOSE),
        (C.GIVE_WAY, {5: 30.0}, False, CLOSE),
        (C.GIVE_WAY, {5: -30.0}, False, CLOSE),
        (C.HEAD_ON, {5: 5.0}, False, CLOSE),
        (C.GIVE_WAY, {5: 30.0, 12: -20.0}, False, CLOSE),
        (C.HEAD_ON, {5: 30.0}, False, NEAR_MISS),
        (C.STAND_ON, {}, False, CLOSE),
        (C.OVERTAKEN, {28: 40.0}, False, CLOSE),
        (C.STAND_ON, {8: 30.0}, False, CLOSE),
        (C.OVERTAKEN, {}, True, CLOSE),
        (C.STAND_ON, {28: -40.0}, False, CLOSE),
        (C.OVERTAKEN, {28: -40.0}, False, CLOSE),
        (C.OVERTAKING, {5: -30.0}, False, CLOSE),
        (C.OVERTAKING, {5: 30.0}, False, NEAR_MISS),
        # Inside the extremis range once (step 20), out again: she stays free to act.
        (C.STAND_ON, {22: 40.0}, False, np.where(np.arange(40) == 20, 24.0, CLOSE)),
    ],
)
def test_the_online_verdict_is_the_compliance_check_step_by_step(kind, turns, slows, ranges):
    """``update_verdicts`` run step by step from the entry (step 2) to the closest approach
    (step 30) on each rule's hand-built track above ends with the verdict of
    ``compliance`` on the whole track, compliant and violating alike."""
    psi, v = _track(turns, speed_change_at=8 if slows else None)
    want = C.compliance(kind, psi, v, ranges, 2, P)["compliant"]
    verdicts = (jnp.zeros(1, bool),) * 3
    kinds = jnp.array([kind], jnp.int32)
    for t in range(2, 31):
        off_course = C.wrap(jnp.array([psi[t] - psi[2]]))
        off_speed = jnp.abs(jnp.array([v[t] / v[2] - 1.0]))
        entered = jnp.array([t == 2])
        verdicts = C.update_verdicts(verdicts, kinds, entered, jnp.array([ranges[t]]), off_course, off_speed, P)
    assert bool(C.kept_rules(verdicts, kinds)[0]) == want


def test_bad_colreg_params_name_the_field():
    with pytest.raises(ValueError, match="ColregParams.safe_distance"):
        C.ColregParams(safe_distance=0.0)
    with pytest.raises(ValueError, match="ColregParams.head_on"):
        C.ColregParams(head_on=4.0)


# The table's relative bearing (deg) and range (NM, with V T = 6.01 NM) of every target of
# every Imazu case at t = 0, as the TUD_RL encoding lists them (see usv_jax.world.imazu).
IMAZU_BEARING_RANGE = {
    1: [(0, 12.02)],
    2: [(45, 8.50)],
    3: [(0, 3.67)],
    4: [(292.5, 4.60)],
    6: [(85, 1.05), (67.5, 4.60)],
    9: [(75, 3.11), (45, 8.50)],
    10: [(45, 8.50), (277.5, 1.57)],
    11: [(315, 8.50), (75, 3.11)],
    13: [(0, 12.02), (275, 1.05), (292.5, 4.60)],
    18: [(22.5, 11.10), (82.5, 1.57), (75, 3.11)],
    19: [(277.5, 1.57), (82.5, 1.57), (22.5, 11.10)],
}


def test_imazu_cases_reproduce_the_table_and_meet_at_one_point():
    from usv_jax.world import imazu

    for k in range(1, 23):
        c = imazu.case(k)
        assert 1 <= len(c["ts_start"]) <= imazu.MAX_TARGETS
        for (x, y, psi), speed in zip(c["ts_start"], c["ts_speed"]):
            g = _encounter((x, y), psi, speed)
            assert float(g["tcpa"]) == pytest.approx(50.0, rel=1e-4) and float(g["dcpa"]) < 1e-3
    vt = 2.0 * 50.0  # the scaled V T [m]
    for k, rows in IMAZU_BEARING_RANGE.items():
        c = imazu.case(k)
        for (beta_deg, range_nm), (x, y, _) in zip(rows, c["ts_start"]):
            off = (np.rad2deg(np.arctan2(y, x)) - beta_deg + 180.0) % 360.0 - 180.0
            assert abs(off) < 0.5, (k, beta_deg, off)
            assert np.hypot(x, y) / vt == pytest.approx(range_nm / 6.01, abs=0.01), k
    with pytest.raises(ValueError, match="imazu case"):
        imazu.case(23)


class _Scripted:
    """An ``algo`` for the evaluator: a fixed policy of the step index (no parameters)."""

    def __init__(self, rudder_of_step):
        self.rudder_of_step = rudder_of_step

    def init_carry(self, n):
        return jnp.zeros((n,), jnp.int32)

    def act(self, params, carry, obs, reset):
        rudder = self.rudder_of_step(carry)
        return carry + 1, jnp.stack([jnp.ones_like(rudder), rudder], -1)


def test_evaluation_reports_near_misses_and_compliance_with_target_vessels():
    """Head-on encounters, 12 episodes: holding course runs into the target (near misses,
    no compliant encounter); a hard starboard turn held from step 10 to 25 (5-12.5 s, well
    before the CPA at 25-50 s) then back to the goal is compliant in most of them."""
    from usv_jax.evaluation import evaluate_params, summarise
    from usv_jax.training.config import EnvConfig

    env, params = EnvConfig(scenario="colreg_headon", n_rays=16).make_eval("colreg_headon")
    straight = _Scripted(lambda t: jnp.zeros(t.shape))
    (ep,) = evaluate_params(straight, {"x": jnp.zeros((1,))}, env, params, 12)
    s = summarise(ep)
    assert s["encounters"] == 12 and s["compliance_rate"] == 0.0 and s["near_miss_rate"] > 0.5
    assert s["compliance_head_on"] == 0.0 and np.isnan(s["compliance_give_way"])
    assert s["violations"]["head_on"] == {"no_apparent_turn": 12}  # it never turned
    swerve = _Scripted(lambda t: jnp.where((t >= 10) & (t < 25), 1.0, jnp.where((t >= 25) & (t < 40), -0.3, 0.0)))
    (ep,) = evaluate_params(swerve, {"x": jnp.zeros((1,))}, env, params, 12)
    s = summarise(ep)
    assert s["compliance_head_on"] >= 0.5 and s["near_miss_rate"] < 0.5, s


def test_colreg_reward_terms_penalise_port_turns_in_head_on_and_a_small_predicted_cpa():
    import dataclasses

    from usv_jax import USVEnv

    env = USVEnv("colreg_headon", pool_size=4, n_rays=16)
    base = env.default_params
    weighted = base.replace(reward=dataclasses.replace(base.reward, colreg_port=1.0, colreg_cpa=1.0))
    _, state = env.reset_to(0)
    # Bring the target within the risk gate: 60 m ahead on a collision course.
    hull = np.asarray(state.obstacles.poly_vertices[0])
    shift = np.array([state.vessel.x + 60.0, state.vessel.y]) - hull.mean(axis=0)
    state = state.replace(obstacles=state.obstacles.replace(poly_vertices=jnp.asarray(hull + shift)))
    state = state.replace(vessel=state.vessel.replace(u=jnp.float32(2.0)))
    step = jax.jit(env.step)

    def terms_after(rudder, params, steps=4):
        s = state
        for t in range(steps):
            _, s, reward, _, _, info = step(jax.random.key(t), s, jnp.array([1.0, rudder]), params)
        return {k: float(v) for k, v in info["reward_terms"].items()}, float(reward)

    port, _ = terms_after(-1.0, weighted)
    starboard, _ = terms_after(1.0, weighted)
    assert port["colreg_port"] < -0.05 and starboard["colreg_port"] == 0.0
    assert port["colreg_cpa"] < -0.3  # still closing on it, DCPA a few metres
    # The paper's reward is unchanged where the weights are 0 (the default).
    plain_terms, plain = terms_after(-1.0, base)
    paper = sum(
        getattr(base.reward, k) * plain_terms[k]
        for k in ("end", "distance", "proximity", "collision", "direction", "drift", "time")
    )
    assert plain == pytest.approx(paper, rel=1e-6, abs=1e-6)
    with_weights = terms_after(-1.0, weighted)[1]
    assert with_weights == pytest.approx(plain + port["colreg_port"] + port["colreg_cpa"], rel=1e-5, abs=1e-5)


def _crossing_from_port(env, meet_ahead):
    """Episode 0 of ``env`` with its target moved onto a collision course from port: both
    ships meet ``meet_ahead`` metres ahead of own ship, the target heading across her bow
    to starboard at 2 m/s from as far to port (bearing -45 deg, contact angle +45 deg),
    own ship at 2 m/s.  Returns (state, own heading at the start)."""
    _, state = env.reset_to(0)
    psi = float(state.vessel.psi)
    fwd, stb = np.array([np.cos(psi), np.sin(psi)]), np.array([-np.sin(psi), np.cos(psi)])
    own = np.array([float(state.vessel.x), float(state.vessel.y)])
    meet = own + meet_ahead * fwd
    hull = np.asarray(state.obstacles.poly_vertices[0])
    centre = hull[np.asarray(state.obstacles.poly_vertex_mask[0])].mean(axis=0)
    c, s = stb  # rotate the hull to the target's new heading
    old = np.asarray(state.obstacles.poly_cruise[0])
    rot = np.arctan2(s, c) - np.arctan2(old[1], old[0])
    R = np.array([[np.cos(rot), -np.sin(rot)], [np.sin(rot), np.cos(rot)]])
    verts = (hull - centre) @ R.T + (meet - meet_ahead * stb)
    obstacles = state.obstacles.replace(
        poly_vertices=state.obstacles.poly_vertices.at[0].set(jnp.asarray(verts, jnp.float32)),
        poly_cruise=state.obstacles.poly_cruise.at[0].set(jnp.asarray(2.0 * stb, jnp.float32)),
        poly_velocity=state.obstacles.poly_velocity.at[0].set(jnp.asarray(2.0 * stb, jnp.float32)),
    )
    return state.replace(obstacles=obstacles, vessel=state.vessel.replace(u=jnp.float32(2.0))), psi


def test_colreg_verdict_term_scores_each_encounter_once_when_it_ends():
    """A head-on target 60 m ahead on a collision course: a starboard turn that passes it
    clear earns ``colreg_verdict`` +1 at the one step its encounter ends (the target past);
    holding on, she passes it within a metre (a near miss, and no apparent turn) and earns
    -1 once; every other step 0.  Its weight moves the reward by exactly that much."""
    import dataclasses

    from usv_jax import USVEnv

    env = USVEnv("colreg_headon", pool_size=4, n_rays=16)
    _, state = env.reset_to(0)
    hull = np.asarray(state.obstacles.poly_vertices[0])
    shift = np.array([state.vessel.x + 60.0, state.vessel.y]) - hull.mean(axis=0)
    state = state.replace(obstacles=state.obstacles.replace(poly_vertices=jnp.asarray(hull + shift)))
    state = state.replace(vessel=state.vessel.replace(u=jnp.float32(2.0)))
    base = env.default_params
    weighted = base.replace(reward=dataclasses.replace(base.reward, colreg_verdict=3.0))
    step = jax.jit(env.step)

    def verdicts(rudder_at):
        s, out = state, []
        for t in range(120):
            a = jnp.array([1.0, rudder_at(t)])
            _, s_next, reward, term, trunc, info = step(jax.random.key(t), s, a, base)
            _, _, weighted_reward, *_ = step(jax.random.key(t), s, a, weighted)
            v = float(info["reward_terms"]["colreg_verdict"])
            assert float(weighted_reward) == pytest.approx(float(reward) + 3.0 * v, abs=1e-4)
            out.append(v)
            s = s_next
            if bool(term | trunc):
                break
        return np.array(out)

    clear = verdicts(lambda t: 0.6 if t < 12 else 0.0)
    assert np.count_nonzero(clear) == 1 and clear.sum() == 1.0
    into = verdicts(lambda t: 0.0)
    assert np.count_nonzero(into) == 1 and into.sum() == -1.0


def test_colreg_stand_on_term_penalises_any_turn_and_exempts_the_cpa_term_before_extremis():
    """A target crossing from port on a collision course (own ship stands on, Rule 17):
    turning either way away from the heading at entry, or slowing down, costs
    ``colreg_stand_on`` (the full weight from the 5 deg or 20% tolerance on); holding
    course and speed costs nothing, and the predicted-CPA term stays 0 while the target is
    beyond the extremis range."""
    import dataclasses

    from usv_jax import USVEnv

    env = USVEnv("colreg_headon", pool_size=4, n_rays=16)
    base = env.default_params
    weighted = base.replace(reward=dataclasses.replace(base.reward, colreg_stand_on=1.0, colreg_cpa=1.0))
    state, psi = _crossing_from_port(env, 50.0)  # they meet in 25 s
    step = jax.jit(env.step)

    hold = float(state.vessel.n) / float(env.vessel.n_max)  # the propeller that keeps 2 m/s

    def terms_after(rudder, propeller=hold, steps=4, params=weighted):
        s = state
        for t in range(steps):
            _, s, _, _, _, info = step(jax.random.key(t), s, jnp.array([propeller, rudder]), params)
        return (
            {k: float(v) for k, v in info["reward_terms"].items()},
            int(s.encounter[0]),
            float(s.encounter_heading[0]),
            float(s.encounter_speed[0]),
            float(jnp.hypot(s.vessel.u, s.vessel.v)),
            float(s.vessel.psi),
        )

    port, kind, entry, entry_speed, *_ = terms_after(-1.0)
    starboard, *_ = terms_after(1.0)
    straight, *_ = terms_after(0.0)
    slowing, *_, speed, _ = terms_after(0.0, propeller=-1.0, steps=8)
    # Latched at the first step (the target is at risk from the start), with the heading
    # and speed the manoeuvre is then measured from.
    assert kind == C.STAND_ON and entry == pytest.approx(psi, abs=0.02)
    assert entry_speed == pytest.approx(2.0, rel=0.01)
    assert port["colreg_stand_on"] < -0.05 and starboard["colreg_stand_on"] < -0.05
    # 0.01 of the term: 0.05 deg of heading or 0.2% of speed (the steady propeller holds
    # 2 m/s to within a few hundredths of a percent).
    assert straight["colreg_stand_on"] == pytest.approx(0.0, abs=1e-2)
    # Full astern on the entry heading: only the speed term can make it negative.
    assert speed < 1.9 and slowing["colreg_stand_on"] == pytest.approx(-min(1.0, (1.0 - speed / 2.0) / 0.2), abs=0.05)
    # The default cap saturates at 1 (the 5 deg tolerance); a larger one keeps counting,
    # here the heading's drift from entry in units of 5 deg (the larger of the two parts).
    capped = weighted.replace(reward=dataclasses.replace(weighted.reward, stand_on_cap=8.0))
    far, *_ = terms_after(-1.0, steps=8)
    far_capped, _, entry, entry_speed, speed, psi_end = terms_after(-1.0, steps=8, params=capped)
    drift = max(abs(float(C.wrap(psi_end - entry))) / np.radians(5.0), abs(speed / entry_speed - 1.0) / 0.2)
    assert far["colreg_stand_on"] == -1.0 and drift > 1.5
    assert far_capped["colreg_stand_on"] == pytest.approx(-min(8.0, drift), rel=1e-3)
    assert straight["colreg_cpa"] == 0.0 and straight["colreg_port"] == 0.0


def test_end_on_violation_ends_the_episode_as_a_failure_at_the_step_a_rule_is_broken():
    """``USVEnv(end_on_violation=True)`` on the crossing from port (own ship stands on):
    a hard turn away ends the episode, as a failure with the collision penalty and
    ``info["violation"]``, at exactly the step where the plain env's online verdict first
    marks the encounter broken; holding course and speed goes on; the held-out suites never
    end on a violation; and the option is refused where there are no target vessels."""
    from usv_jax import USVEnv
    from usv_jax.agents.rollout import episode_means, step_stats
    from usv_jax.training.config import EnvConfig

    plain = USVEnv("colreg_headon", pool_size=4, n_rays=16)
    ending = USVEnv("colreg_headon", pool_size=4, n_rays=16, end_on_violation=True)
    state, _ = _crossing_from_port(plain, 50.0)
    hold = float(state.vessel.n) / float(plain.vessel.n_max)
    params = plain.default_params
    step_plain, step_ending = jax.jit(plain.step), jax.jit(ending.step)

    def sail(rudder, steps=12):
        s, broke_at, ended_at = state, None, None
        for t in range(steps):
            a, k = jnp.array([hold, rudder]), jax.random.key(t)
            _, s_next, r_plain, term_plain, *_ = step_plain(k, s, a, params)
            _, _, r_end, term, trunc, info = step_ending(k, s, a, params)
            assert not bool(term_plain)
            if broke_at is None and bool(s_next.encounter_broken[0]):
                broke_at = t
            if bool(term):
                ended_at = t
                assert bool(info["violation"]) and not bool(info["success"]) and not bool(trunc)
                assert float(info["reward_terms"]["collision"]) == -1.0
                assert float(r_end) == pytest.approx(float(r_plain) - params.reward.collision, abs=1e-3)
                # The training metrics count it: one episode ended, by a violation.
                assert float(episode_means(step_stats(info))["violation"]) == 1.0
                break
            assert not bool(info["violation"]) and float(r_end) == pytest.approx(float(r_plain), abs=1e-5)
            s = s_next
        return broke_at, ended_at

    broke_at, ended_at = sail(-1.0)
    assert broke_at is not None and ended_at == broke_at
    assert sail(0.0) == (None, None)
    cfg = EnvConfig(scenario="colreg_headon", n_rays=16, end_on_violation=True)
    assert cfg.make()[0].end_on_violation and not cfg.make_eval("colreg_headon_val")[0].end_on_violation
    with pytest.raises(ValueError, match=r"USVEnv.end_on_violation=True is invalid: .*here scenario='open_water'"):
        USVEnv("open_water", pool_size=2, n_rays=16, end_on_violation=True)


def test_colreg_extremis_term_penalises_only_a_port_turn_once_the_stand_on_target_is_close():
    """The same crossing from port, 15 m from the meeting point (the target within the
    25 m extremis range): the stand-on term no longer counts, and ``colreg_extremis`` costs
    a turn to port (Rule 17(c)) and nothing for holding on or turning to starboard."""
    from usv_jax import USVEnv

    env = USVEnv("colreg_headon", pool_size=4, n_rays=16)
    state, _ = _crossing_from_port(env, 15.0)
    hold = float(state.vessel.n) / float(env.vessel.n_max)
    step = jax.jit(env.step)

    def terms_after(rudder, steps=4):
        s = state
        for t in range(steps):
            _, s, _, _, _, info = step(jax.random.key(t), s, jnp.array([hold, rudder]), env.default_params)
        assert int(s.encounter[0]) == C.STAND_ON
        return {k: float(v) for k, v in info["reward_terms"].items()}

    port, starboard, straight = terms_after(-1.0), terms_after(1.0), terms_after(0.0)
    assert port["colreg_extremis"] < -0.3 and starboard["colreg_extremis"] == 0.0 == straight["colreg_extremis"]
    assert port["colreg_stand_on"] == starboard["colreg_stand_on"] == 0.0


def test_imazu_suite_is_evaluation_only_and_reported_per_case():
    from usv_jax.evaluation import evaluate_params, summarise
    from usv_jax.training.config import EnvConfig
    from usv_jax.world import scenarios as S

    env, params = EnvConfig(scenario="imazu", n_rays=16).make_eval("imazu")
    assert env.num_scenarios == 22 and env.has_traffic
    with pytest.raises(ValueError, match="cannot be trained on"):
        EnvConfig(scenario="imazu", pool_size=4).make(allow_eval_seeds=True)
    straight = _Scripted(lambda t: jnp.zeros(t.shape))  # holds course into every encounter
    (ep,) = evaluate_params(straight, {"x": jnp.zeros((1,))}, env, params, 22)
    s = summarise(ep)
    cases = s["per_episode"]
    assert len(cases) == 22 and [len(c["types"]) for c in cases[:5]] == [1, 1, 1, 1, 2]
    assert cases[0]["types"] == ["head_on"] and not cases[0]["passed"]  # case 1 runs into the target
    assert s["passed_and_compliant"] < 22
    assert len(S.EVAL_SUITES["imazu"][1]) == 22


def test_traffic_episodes_start_under_way_and_see_out_to_the_encounter_range():
    """Encounters are timed for own ship at its design speed, so traffic episodes start at
    that speed with the propeller that holds it (a steady command keeps it there), and the
    lidar reaches the classifier's encounter range; the obstacle families keep the paper's
    start at rest and 50 m lidar.  With ``rudder_only`` the propeller command is ignored."""
    from usv_jax import USVEnv
    from usv_jax.dynamics.maneuvers import self_propulsion_rps

    env = USVEnv("colreg_headon", pool_size=2, n_rays=16)
    assert env.lidar.max_range == P.range_max and env.start_speed == env.vessel.design_speed
    _, state = env.reset_to(0)
    assert float(state.vessel.u) == pytest.approx(2.0) and float(state.vessel.v) == 0.0
    n = float(state.vessel.n)
    assert n == pytest.approx(float(self_propulsion_rps(env.vessel)), rel=1e-6) and n > 0
    hold = jnp.array([n / float(env.vessel.n_max), 0.0])
    step = jax.jit(env.step)
    s = state
    for t in range(20):  # 10 s of a steady command: speed and heading stay where they were
        _, s, *_ = step(jax.random.key(t), s, hold, env.default_params)
    assert float(s.vessel.u) == pytest.approx(2.0, rel=0.01)
    assert float(s.vessel.psi) == pytest.approx(float(state.vessel.psi), abs=1e-3)

    paper = USVEnv("paper_simple", pool_size=2, n_rays=16)
    _, rest = paper.reset_to(0)
    assert paper.lidar.max_range == 50.0 and float(rest.vessel.u) == 0.0 and float(rest.vessel.n) == 0.0
    slow = USVEnv("colreg_headon", pool_size=2, n_rays=16, start_speed=0.0, max_range=50.0)
    _, s0 = slow.reset_to(0)
    assert float(s0.vessel.u) == 0.0 and float(s0.vessel.n) == 0.0 and slow.lidar.max_range == 50.0
    with pytest.raises(ValueError, match=r"start_speed=-1.0 is invalid"):
        USVEnv("colreg_headon", pool_size=2, start_speed=-1.0)

    # Rudder only: the propeller command is ignored (full astern, full ahead and a NaN-free
    # zero all sail the same track) and the propeller holds the start speed's revolutions.
    steer = USVEnv("colreg_headon", pool_size=2, n_rays=16, rudder_only=True)
    step = jax.jit(steer.step)
    ends = []
    for throttle in (-1.0, 0.0, 1.0):
        s = state
        for t in range(20):
            _, s, *_ = step(jax.random.key(t), s, jnp.array([throttle, 0.0]), steer.default_params)
        ends.append(s.vessel)
        assert float(s.vessel.n) == pytest.approx(n, rel=1e-6)
        assert float(s.vessel.u) == pytest.approx(2.0, rel=0.01)
    for other in ends[1:]:
        np.testing.assert_array_equal(np.asarray(other.x), np.asarray(ends[0].x))
    s = state
    for t in range(20):  # a hard turn costs speed, which the propeller does not make up
        _, s, *_ = step(jax.random.key(t), s, jnp.array([1.0, 1.0]), steer.default_params)
    assert float(s.vessel.u) < 1.5 and float(s.vessel.n) == pytest.approx(n, rel=1e-6)
    with pytest.raises(ValueError, match=r"rudder_only=True is invalid: .*start_speed=0"):
        USVEnv("paper_simple", pool_size=2, rudder_only=True)


def _square(cx, cy, half=2.0):
    return [(cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half), (cx - half, cy + half)]


def test_target_observation_lists_seen_targets_nearest_first_in_the_body_frame():
    """Hand-built: own ship at the origin heading +y (psi 90 deg) at 2 m/s, so her starboard
    side is world -x; a target 40 m ahead crossing from port to starboard (heading -x), one
    20 m astern on her course and faster, one beyond the encounter range, and a drifting
    float (not a target).  The encounter types are the env's latched ones, passed in."""
    from usv_jax.dynamics.integrate import VesselState
    from usv_jax.env import observation as O
    from usv_jax.world.obstacles import make_obstacles

    cruise = [(-1.5, 0.0), (0.0, 2.5), (0.0, -1.0), (0.0, 0.0)]
    obstacles = make_obstacles(
        polygons=[_square(0.0, 40.0), _square(0.0, -20.0), _square(0.0, 130.0), _square(10.0, 0.0)],
        polygon_moving=[True, True, True, True],
        polygon_cruise=cruise,
        polygon_velocities=cruise,
        n_polygons=5,
    )
    own = VesselState.create(x=0.0, y=0.0, psi=np.pi / 2, u=2.0)
    encounter = jnp.array([C.STAND_ON, C.OVERTAKEN, C.NONE, C.NONE, C.NONE], jnp.int32)
    args = (own, jnp.array([0.0, 2.0]), obstacles, encounter, P.range_max, 2.0)
    blocks = np.asarray(O.encode_targets("ais_encounter", *args)).reshape(5, 12)
    ais = np.asarray(O.encode_targets("ais", *args)).reshape(5, 7)
    assert O.target_block_size("ais") == 7 and O.target_block_size("ais_encounter") == 12
    np.testing.assert_array_equal(blocks[:, :7], ais)
    # Nearest first: the ship astern (20 m), then the crossing one (40 m).  Entries: seen,
    # position (ahead, starboard) / 120 m, velocity relative to own ship (ahead, starboard)
    # / 2 m/s, cos and sin of the target's course minus own heading (sin +1: heading 90 deg
    # to starboard of own ship).
    astern, crossing = blocks[0], blocks[1]
    np.testing.assert_allclose(astern[:7], [1, -20 / 120, 0, 0.25, 0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(crossing[:7], [1, 40 / 120, 0, -1.0, 0.75, 0, 1], atol=1e-6)
    np.testing.assert_array_equal(crossing[7:], [0, 0, 1, 0, 0])  # stand-on
    np.testing.assert_array_equal(astern[7:], [0, 0, 0, 0, 1])  # overtaken
    # Beyond 120 m, the float (no cruise) and the empty slot read as nothing.
    np.testing.assert_array_equal(blocks[2:], 0.0)
    # With own heading change since each encounter's entry, / 15 deg: she entered the
    # stand-on one heading 10 deg further to port (80 deg; now 10 deg to starboard of it)
    # and the overtaken one 90 deg to starboard (clipped at -4); none latched reads 0.
    entry = jnp.deg2rad(jnp.array([80.0, 180.0, 0.0, 0.0, 0.0]))
    turned = np.asarray(O.encode_targets("ais_encounter_heading", *args, entry)).reshape(5, 13)
    assert O.target_block_size("ais_encounter_heading") == 13
    np.testing.assert_array_equal(turned[:, :12], blocks)
    np.testing.assert_allclose(turned[:, 12], [-4.0, 10 / 15, 0, 0, 0], atol=1e-5)
    with pytest.raises(ValueError, match="entry_heading=None"):
        O.encode_targets("ais_encounter_heading", *args)
    # With what an ARPA radar shows: range / 120 m, TCPA / 60 s and DCPA / 120 m.  The ship
    # astern closes at 0.5 m/s straight on (CPA 0 m in 40 s); the crossing one, relative
    # velocity (-1.5, -2) m/s from 40 m ahead, is closest after 80 / 6.25 = 12.8 s, at
    # (-19.2, 14.4) m: 24 m.  A target whose CPA is behind reads its range as the DCPA.
    arpa = np.asarray(O.encode_targets("ais_encounter_heading_cpa", *args, entry)).reshape(5, 16)
    assert O.target_block_size("ais_encounter_heading_cpa") == 16
    np.testing.assert_array_equal(arpa[:, :13], turned)
    np.testing.assert_allclose(arpa[0, 13:], [20 / 120, 40 / 60, 0.0], atol=1e-5)
    np.testing.assert_allclose(arpa[1, 13:], [40 / 120, 12.8 / 60, 24 / 120], atol=1e-5)
    np.testing.assert_array_equal(arpa[2:], 0.0)
    opening = (own, jnp.array([0.0, 2.6]), *args[2:])  # now a little faster than the ship astern
    away = np.asarray(O.encode_targets("ais_encounter_heading_cpa", *opening, entry)).reshape(5, 16)
    np.testing.assert_allclose(away[0, 13:], [20 / 120, -1.0, 20 / 120], atol=1e-5)  # tcpa -200 s, clipped
    # With Rule 17(b)'s switch: 1 where own ship stands on for the target and it is within
    # 25 m (the overtaken ship astern at 20 m), 0 for the stand-on one at 40 m; within a
    # 50 m extremis range both; a give-way target as near reads 0 (she acts from the start).
    name = "ais_encounter_heading_cpa_extremis"
    assert O.target_block_size(name) == 17
    switch = np.asarray(O.encode_targets(name, *args, entry)).reshape(5, 17)
    np.testing.assert_array_equal(switch[:, :16], arpa)
    np.testing.assert_array_equal(switch[:, 16], [1, 0, 0, 0, 0])
    wider = np.asarray(O.encode_targets(name, *args, entry, P.min_alteration, 50.0)).reshape(5, 17)
    np.testing.assert_array_equal(wider[:, 16], [1, 1, 0, 0, 0])
    give_way = (*args[:3], jnp.array([C.STAND_ON, C.GIVE_WAY, 0, 0, 0], jnp.int32), *args[4:])
    np.testing.assert_array_equal(np.asarray(O.encode_targets(name, *give_way, entry)).reshape(5, 17)[:, 16], 0)


def test_target_range_lists_targets_beyond_the_encounter_range_on_its_own_scale():
    """``USVEnv(target_range=...)``: an AIS receiver that reaches beyond the classifier's
    120 m lists a target before its encounter can begin, positions scaled by that range;
    the default lists it from 120 m; a bad range names the field."""
    from usv_jax import USVEnv
    from usv_jax.world import imazu
    from usv_jax.world.scenarios import EVAL_SEED_BASE

    case_1 = dict(scenario_seeds=(EVAL_SEED_BASE + 1,), allow_eval_seeds=True, n_rays=4, target_obs="ais")
    near = USVEnv("imazu", **case_1)
    far = USVEnv("imazu", **case_1, target_range=250.0)
    assert near.target_range == P.range_max and far.target_range == 250.0
    c = imazu.case(1)  # head-on: the target starts 200 m dead ahead
    start = float(np.hypot(*(c["ts_start"][0, :2] - c["os_start"][:2])))
    assert start > P.range_max
    at = 8 + 4  # after the ego entries and the rays
    (obs_near, _), (obs_far, _) = near.reset_to(0), far.reset_to(0)
    assert float(obs_near[at]) == 0.0  # out of the encounter range: not listed
    assert float(obs_far[at]) == 1.0 and float(obs_far[at + 1]) == pytest.approx(start / 250.0, rel=1e-4)
    with pytest.raises(ValueError, match=r"USVEnv.target_range=0.0 is invalid: metres > 0"):
        USVEnv("colreg_headon", pool_size=2, n_rays=4, target_obs="ais", target_range=0.0)


def test_the_env_appends_the_target_list_with_the_encounter_types_it_latched():
    """``target_obs="ais_encounter"``: the observation grows by one block per target slot,
    and after a few steps the nearest target's one-hot type is the env's latched one;
    ``"ais_encounter_heading"`` adds own heading change since the entry, and Rule 17(b)'s
    switch (``..._cpa_extremis``) reads 1 exactly while she stands on for a target within
    25 m; the option is refused where there are no target vessels or the layout is the
    paper's.  Only the switch's mode is stepped: its blocks begin with the other modes'
    (``encode_targets``, tested above), so one compiled env covers them."""
    from usv_jax import USVEnv
    from usv_jax.env import observation as O
    from usv_jax.training.config import TrainConfig, apply_overrides

    plain = USVEnv("colreg_crossing", pool_size=2, n_rays=16)
    env = USVEnv("colreg_crossing", pool_size=2, n_rays=16, target_obs="ais_encounter_heading_cpa_extremis")
    slots = env.pool.n_polygons
    for mode in O.TARGET_OBS[2:]:
        sized = USVEnv("colreg_crossing", pool_size=2, n_rays=16, target_obs=mode)
        assert sized.observation_size == plain.observation_size + slots * O.target_block_size(mode)
    obs, state = env.reset_to(0)
    assert obs.shape == (env.observation_size,)
    step, plain_step = jax.jit(env.step), jax.jit(plain.step)
    plain_obs, plain_state = plain.reset_to(0)
    action = jnp.array([float(env.start_rps / env.vessel.n_max), 0.0])  # hold course and speed
    for t in range(60):  # until the target's encounter is latched (it enters within 120 m)
        obs, state, *_ = step(jax.random.key(t), state, action, env.default_params)
        plain_obs, plain_state, *_ = plain_step(jax.random.key(t), plain_state, action, plain.default_params)
        if int(state.encounter[0]) != C.NONE:
            break
    np.testing.assert_array_equal(obs[: plain.observation_size], plain_obs)  # the list is appended, nothing else
    blocks = np.asarray(obs[plain.observation_size :]).reshape(slots, -1)
    latched = int(state.encounter[0])  # colreg_crossing has one target, in slot 0
    assert int(state.step) == t + 1  # still the first episode
    assert latched in (C.GIVE_WAY, C.STAND_ON)
    assert blocks[0, 0] == 1.0 and blocks[0, 7 + latched - 1] == 1.0 and blocks[0, 7:12].sum() == 1.0
    np.testing.assert_array_equal(blocks[1:], 0.0)
    # Own heading change since the entry: 0 on the way in (course held), to starboard (+)
    # once she turns starboard after it.
    heading, rng, switch = 12, 13, 16  # entries of a target's block: heading change, range, switch
    assert blocks[0, heading] == 0.0
    for k in range(5):
        obs, state, *_ = step(jax.random.key(100 + k), state, jnp.array([action[0], 0.5]), env.default_params)
    turned = float(C.wrap(state.vessel.psi - state.encounter_heading[0])) / float(P.min_alteration)
    last = np.asarray(obs[plain.observation_size :]).reshape(slots, -1)[0, heading]
    assert turned > 0.05 and last == pytest.approx(turned, abs=1e-5)
    # The switch, on the crossing from port (own ship stands on) with course and speed held:
    # 0 while the target is beyond 25 m, 1 from the step its range falls below.
    state, _ = _crossing_from_port(env, 50.0)
    seen = []
    for t in range(40):
        obs, state, *_ = step(jax.random.key(200 + t), state, action, env.default_params)
        block = np.asarray(obs[plain.observation_size :]).reshape(slots, -1)[0]
        stand_on = int(state.encounter[0]) == C.STAND_ON
        assert block[switch] == float(stand_on and block[rng] * P.range_max < P.extremis_range)
        seen.append(block[switch])
    assert seen[0] == 0.0 and 1.0 in seen
    for bad in (dict(scenario="paper_simple"), dict(scenario="colreg_crossing", obs_mode="paper")):
        with pytest.raises(ValueError, match="target_obs='ais' is invalid"):
            USVEnv(**bad, pool_size=2, n_rays=16, target_obs="ais")
    with pytest.raises(ValueError, match="target_obs='radar' is invalid"):
        USVEnv("colreg_crossing", pool_size=2, target_obs="radar")
    cfg = apply_overrides(TrainConfig(), ["env.scenario=colreg_crossing", "env.target_obs=ais"])
    assert cfg.env.target_obs == "ais"


def test_a_target_turns_rigidly_by_its_course_change_after_its_delay():
    """A square target heading +x at 2 m/s, to turn 30 deg to starboard after 1 s: nothing
    turns during the delay, then hull and cruise velocity turn together at the target turn
    rate until the change is made; a target without a change never turns."""
    from usv_jax.world.obstacles import TARGET_TURN_RATE, make_obstacles, move_obstacles

    obstacles = make_obstacles(
        polygons=[_square(20.0, 0.0), _square(-20.0, 0.0)],
        polygon_moving=[True, True],
        polygon_cruise=[(2.0, 0.0), (2.0, 0.0)],
        polygon_turn=[(1.0, np.radians(30.0)), (0.0, 0.0)],
    )
    dt = 0.5
    move = jax.jit(
        lambda o: move_obstacles(
            o, jnp.zeros((1, 2)), jnp.zeros((1, 2)), jax.random.key(0), dt, jnp.zeros(2), 0.0, 0.0, 1.0, turning=True
        )[0]
    )
    sides = lambda o: np.linalg.norm(
        np.diff(np.asarray(o.poly_vertices[0, :4]), axis=0, append=np.asarray(o.poly_vertices[0, :1])), axis=1
    )
    heading = lambda o, k=0: np.degrees(np.arctan2(*np.asarray(o.poly_cruise[k])[::-1]))
    o = obstacles
    for _ in range(2):  # the 1 s delay
        o = move(o)
    assert heading(o) == pytest.approx(0.0, abs=1e-6)
    o = move(o)
    assert heading(o) == pytest.approx(np.degrees(TARGET_TURN_RATE * dt), rel=1e-4)
    for _ in range(40):
        o = move(o)
    assert heading(o) == pytest.approx(30.0, abs=1e-3) and float(o.poly_turn[0, 1]) == pytest.approx(0.0, abs=1e-6)
    assert np.linalg.norm(np.asarray(o.poly_cruise[0])) == pytest.approx(2.0, rel=1e-5)
    np.testing.assert_allclose(sides(o), sides(obstacles), rtol=1e-4)  # a rigid turn
    assert heading(o, 1) == 0.0
    with pytest.raises(ValueError, match="polygon_turn"):
        make_obstacles(polygons=[_square(0.0, 0.0)], polygon_turn=[(-1.0, 0.1)])


def test_targets_that_yield_make_standing_on_safe_and_leave_the_held_out_suites_as_they_are():
    """With ``target_yield=1`` the give-way target of a crossing in which own ship stands on
    turns to starboard (the others that the rules ask to manoeuvre turn too; a stand-on
    target never does); the geometry at the start is the same as without; the held-out
    suites never yield.  Holding course and speed, own ship then passes such a target
    clear (by 10 m) in most stand-on scenarios, and in none without."""
    from usv_jax import USVEnv
    from usv_jax.training.config import EnvConfig

    kw = dict(pool_size=32, n_rays=16)
    plain, yielding = USVEnv("colreg_crossing", **kw), USVEnv("colreg_crossing", target_yield=1.0, **kw)
    np.testing.assert_array_equal(np.asarray(plain.pool.poly_vertices), np.asarray(yielding.pool.poly_vertices))
    assert not np.any(np.asarray(plain.pool.poly_turn))
    change = np.asarray(yielding.pool.poly_turn[:, 0, 1])
    params = plain.default_params
    hold = jnp.tile(jnp.array([plain.start_rps / float(plain.vessel.n_max), 0.0]), (32, 1))

    first_centre = jax.jit(jax.vmap(lambda o: C.targets_of(o)[0][0]))  # jitted: op by op, each step compiles

    def closest(env):
        _, s = jax.jit(jax.vmap(env.reset_to, in_axes=(0, None)))(jnp.arange(32), params)
        step = jax.jit(lambda k, s: env.step_batch(k, s, hold, params))
        best, kinds, alive = np.full(32, np.inf), np.zeros(32, int), np.ones(32, bool)
        for t in range(120):
            centre = np.asarray(first_centre(s.obstacles))
            r = np.hypot(centre[:, 0] - np.asarray(s.vessel.x), centre[:, 1] - np.asarray(s.vessel.y))
            best = np.where(alive, np.minimum(best, r), best)
            kinds = np.where(kinds == C.NONE, np.asarray(s.encounter[:, 0]), kinds)
            _, s, _, _, _, info = step(jax.random.key(t), s)
            alive &= ~np.asarray(info["done"])
        return best, kinds

    (best_plain, kinds), (best_yield, _) = closest(plain), closest(yielding)
    stand_on, give_way = kinds == C.STAND_ON, kinds == C.GIVE_WAY
    assert stand_on.sum() >= 8 and give_way.sum() >= 8
    assert np.all(change[stand_on] >= np.radians(40.0)) and np.all(change[give_way] == 0.0)
    assert np.mean(best_plain[stand_on] >= 10.0) == 0.0 and np.mean(best_yield[stand_on] >= 10.0) > 0.5
    eval_env, _ = EnvConfig(scenario="colreg_crossing", n_rays=16, target_yield=1.0).make_eval("colreg_crossing_val")
    assert eval_env.target_yield == 0.0 and not np.any(np.asarray(eval_env.pool.poly_turn))
    with pytest.raises(ValueError, match=r"USVEnv.target_yield=0.5 is invalid"):
        USVEnv("paper_simple", pool_size=2, target_yield=0.5)
    with pytest.raises(ValueError, match=r"USVEnv.target_yield=1.5 is invalid"):
        USVEnv("colreg_crossing", pool_size=2, target_yield=1.5)


def _pilot_obs(goal_deg=0.0, target=None, kind=C.NONE, second=None, second_kind=C.NONE, list_range=120.0):
    """An ego observation (4 rays with velocity, 2 target slots, a target list reaching
    ``list_range`` [m]) of own ship at her design speed, with a target ``(x ahead, y to
    starboard, vx, vy)`` [m, m/s relative] latched as ``kind`` (and another, ``second``,
    as ``second_kind``)."""
    obs = np.zeros(8 + 8 + 2 * 12, np.float32)
    obs[:8] = [0.5, np.cos(np.radians(goal_deg)), np.sin(np.radians(goal_deg)), 1.0, 0.0, 0.0, 0.7, 0.0]
    for slot, (t, k) in enumerate(((target, kind), (second, second_kind))):
        if t is not None:
            x, y, vx, vy = t
            at = 16 + 12 * slot
            obs[at : at + 7] = [1.0, x / list_range, y / list_range, vx / 2.0, vy / 2.0, 1.0, 0.0]
            if k != C.NONE:
                obs[at + 7 + k - 1] = 1.0
    return jnp.asarray(obs)[None]


def _pilot_act(obs, carry=None, list_range=120.0, **options):
    """(carry, action) of a pilot for :func:`_pilot_obs`'s layout (cruise throttle 0.7), a
    fresh episode unless ``carry`` is given."""
    from usv_jax.agents.colreg_pilot import ColregPilot

    pilot = ColregPilot(4, True, 2, list_range, 2.0, 4.0, 0.5, cruise_throttle=0.7, **options)
    reset = jnp.array([carry is None])
    return pilot.act(None, pilot.init_carry(1) if carry is None else carry, obs, reset)


def _pilot_rudder(obs, carry=None, list_range=120.0, **options):
    carry, action = _pilot_act(obs, carry, list_range, **options)
    throttle = float(action[0, 0]) / 0.7
    # The cruise propeller speed, or one within Rule 17's 20% band standing on.
    assert throttle == pytest.approx(1.0) or (carry.mode[0] == 2 and abs(throttle - 1.0) < 0.2), throttle
    return float(action[0, 1]), carry


def test_the_colreg_pilot_gives_way_to_starboard_and_stands_on_until_extremis():
    # No target: steer for the goal (30 deg to starboard: full starboard rudder).
    assert _pilot_rudder(_pilot_obs(30.0))[0] == pytest.approx(1.0)
    # Head-on, 100 m dead ahead and closing at 4 m/s, goal dead ahead: a starboard turn,
    # to a set course at least min_turn (20 deg) off the heading it began at.
    rudder, carry = _pilot_rudder(_pilot_obs(0.0, (100.0, 0.0, -4.0, 0.0), C.HEAD_ON))
    assert rudder > 0.5 and float(carry.ref[0] - carry.origin[0]) >= np.radians(20.0)
    # Its CPA behind (the target past and opening): back to the goal (30 deg to port).
    assert _pilot_rudder(_pilot_obs(-30.0, (-20.0, 30.0, -4.0, 0.0), C.HEAD_ON), carry)[0] == pytest.approx(-1.0)
    # Crossing from port on a collision course (50 m ahead, 50 m to port, the target
    # heading across at 2 m/s): hold the heading the encounter began with, within the
    # 4 deg band, however the goal lies ...
    rudder, carry = _pilot_rudder(_pilot_obs(30.0, (50.0, -50.0, -2.0, 2.0), C.STAND_ON))
    assert abs(rudder) <= 2.0 * np.radians(4.0) + 1e-6
    # ... until the target is within the extremis range: then turn, never to port.
    assert _pilot_rudder(_pilot_obs(30.0, (14.0, -14.0, -2.0, 2.0), C.STAND_ON), carry)[0] > 0.5


def test_a_pilot_with_foresight_gives_way_to_a_target_the_checks_have_not_yet_classified():
    """anticipate_m: with a target list reaching 200 m, a ship dead ahead at 150 m and
    closing at 4 m/s (head-on by geometry, but beyond the checks' 120 m, so not latched)
    is left to the goal by the plain pilot and given way to, to starboard, by the one that
    classifies it itself out to 200 m, which keeps that type while the target is ahead."""
    far = _pilot_obs(0.0, (150.0, 0.0, -4.0, 0.0), list_range=200.0)
    assert abs(_pilot_rudder(far, list_range=200.0)[0]) < 1e-3
    rudder, carry = _pilot_rudder(far, list_range=200.0, anticipate_m=200.0)
    assert rudder > 0.5 and int(carry.mode[0]) == 1 and int(carry.foreseen[0, 0]) == C.HEAD_ON
    # After the turn the CPA (25 m to port) is no risk any more; the type is kept until past.
    off = _pilot_obs(0.0, (140.0, -25.0, -4.0, 0.0), list_range=200.0)
    _, carry = _pilot_rudder(off, carry, list_range=200.0, anticipate_m=200.0)
    assert int(carry.foreseen[0, 0]) == C.HEAD_ON and int(carry.mode[0]) == 1
    with pytest.raises(ValueError, match=r"ColregPilot.anticipate_m=-1.0 is invalid"):
        _pilot_rudder(far, anticipate_m=-1.0)


def test_the_rule17_first_pilot_stands_on_before_it_gives_way_until_a_deadline():
    from usv_jax.agents.colreg_pilot import PILOTS

    rule17 = PILOTS["colreg_pilot_rule17"]  # stand-on deadline 20 m, give-way deadline 35 m
    # On collision courses: one crossing from port (own ship stands on), 71 m off, and one
    # crossing from starboard (own ship gives way), 85 m off; the goal dead ahead.
    stand_on = (50.0, -50.0, -2.0, 2.0)
    both = _pilot_obs(0.0, stand_on, C.STAND_ON, (60.0, 60.0, -2.0, -2.0), C.GIVE_WAY)
    # The default pilot gives way at once (a starboard turn) ...
    assert _pilot_rudder(both)[0] > 0.5
    # ... the rule17_first one holds its heading (within the 4 deg band) ...
    rudder, carry = _pilot_rudder(both, **rule17)
    assert abs(rudder) <= 2.0 * np.radians(4.0) + 1e-6 and int(carry.mode[0]) == 2
    # ... until the ship to give way to is within its 35 m deadline: then a starboard turn.
    late = _pilot_obs(0.0, stand_on, C.STAND_ON, (21.0, 21.0, -2.0, -2.0), C.GIVE_WAY)
    rudder, carry = _pilot_rudder(late, carry, **rule17)
    assert rudder > 0.5 and int(carry.mode[0]) == 1
    # The late variant (give-way deadline 20 m) still holds there, 30 m off, and turns to
    # starboard once the ship to give way to is within 20 m.
    rule17_late = PILOTS["colreg_pilot_rule17_late"]
    rudder, carry = _pilot_rudder(both, **rule17_late)
    rudder, carry = _pilot_rudder(late, carry, **rule17_late)
    assert abs(rudder) <= 2.0 * np.radians(4.0) + 1e-6 and int(carry.mode[0]) == 2
    closer = _pilot_obs(0.0, stand_on, C.STAND_ON, (13.0, 13.0, -2.0, -2.0), C.GIVE_WAY)
    rudder, carry = _pilot_rudder(closer, carry, **rule17_late)
    assert rudder > 0.5 and int(carry.mode[0]) == 1
    with pytest.raises(ValueError, match=r"ColregPilot.extremis_speeds=\(-0.5,\) is invalid"):
        _pilot_rudder(late, extremis_speeds=(-0.5,))


def test_a_damped_pilot_stops_a_turn_under_way_when_it_begins_to_stand_on():
    """hold_damping: a stand-on encounter (the crossing from port of the test above) that
    begins while own ship yaws to starboard (r L / U0 = 0.1) is judged from the heading at
    entry, so the pilot damped 4 times counters the yaw with 3 x 0.1 more port rudder than
    the plain one, and the same as the plain one where it seeks the goal; seek_limit_deg
    caps the course error of a turn for the goal (5 deg: a rudder of 2 x 5 deg in radians)."""
    from usv_jax.agents.colreg_pilot import PILOTS

    stand_on = _pilot_obs(0.0, (50.0, -50.0, -2.0, 2.0), C.STAND_ON)
    stand_on = stand_on.at[0, 5].set(0.1)
    plain, carry = _pilot_rudder(stand_on)
    damped, carry_damped = _pilot_rudder(stand_on, **PILOTS["colreg_pilot_rule17_late_damped"])
    assert int(carry.mode[0]) == 2 and int(carry_damped.mode[0]) == 2
    assert damped == pytest.approx(plain - 0.3, abs=1e-5) and damped < 0.0
    seeking = _pilot_obs(0.0).at[0, 5].set(0.1)
    assert _pilot_rudder(seeking, hold_damping=4.0)[0] == pytest.approx(_pilot_rudder(seeking)[0])
    assert _pilot_rudder(_pilot_obs(30.0), seek_limit_deg=5.0)[0] == pytest.approx(2.0 * np.radians(5.0), abs=1e-5)
    with pytest.raises(ValueError, match=r"ColregPilot.hold_damping=0.5 is invalid"):
        _pilot_rudder(seeking, hold_damping=0.5)
    with pytest.raises(ValueError, match=r"ColregPilot.seek_limit_deg=0.0 is invalid"):
        _pilot_rudder(seeking, seek_limit_deg=0.0)
    with pytest.raises(ValueError, match=r"ColregPilot.hold_damping=4.0 is invalid with steering='course'"):
        _pilot_rudder(seeking, hold_damping=4.0, steering="course")


def test_a_clear_seeking_pilot_turns_for_the_goal_only_on_courses_that_pass_targets_clear():
    """seek_clear: with no encounter latched, the goal dead ahead and a ship 60 m dead ahead
    closing at 4 m/s (its CPA 0 m on the goal's course), the plain pilot steers for the goal
    (no rudder) and the clear-seeking one for the course nearest the goal that passes it at
    least clear_m (25 m) off; a ship already passing wide leaves the goal's course alone."""
    from usv_jax.agents.colreg_pilot import PILOTS

    ahead = _pilot_obs(0.0, (60.0, 0.0, -4.0, 0.0))
    assert abs(_pilot_rudder(ahead)[0]) < 1e-3
    rudder, carry = _pilot_rudder(ahead, **PILOTS["colreg_pilot_rule17_late_clear"])
    assert int(carry.mode[0]) == 0 and abs(rudder) > 0.3
    wide = _pilot_obs(0.0, (60.0, 40.0, -4.0, 0.0))
    assert abs(_pilot_rudder(wide, seek_clear=True)[0]) < 1e-3


def test_a_pilot_may_hold_a_stand_on_course_slower_and_past_a_target_that_passes_clear():
    """hold_slow: standing on for a ship crossing from port (57 m off) while one crossing
    from starboard (80 m off, its CPA under clear_m) asks to give way, the late pilot holds
    at the speed that passes widest (here the cruise) and the slow-holding one at the
    band's slowest (-15%).  emergency_m: a ship own ship overtakes, 19 m off and within the
    late pilot's 20 m deadline, that would pass 15 m off (above the 10 m safe distance, under
    clear_m) ends the late pilot's hold, but not the hold of one whose emergency is a CPA
    under 12.5 m; one that would pass 8 m off ends both."""
    from usv_jax.agents.colreg_pilot import PILOTS, ColregPilot

    late = PILOTS["colreg_pilot_rule17_late"]
    stand_on = (50.0, -50.0, -2.0, 2.0)

    def throttle_and_mode(obs, **options):
        carry, action = _pilot_act(obs, **(late | options))
        return round(float(action[0, 0]) / 0.7, 4), int(carry.mode[0])

    waiting = _pilot_obs(0.0, (38.0, -43.0, -2.0, 1.8), C.STAND_ON, (65.0, 47.0, -0.5, -0.5), C.GIVE_WAY)
    assert throttle_and_mode(waiting) == (1.0, 2)
    assert throttle_and_mode(waiting, hold_slow=True) == (0.85, 2)
    alongside = _pilot_obs(0.0, stand_on, C.STAND_ON, (12.0, 15.0, -1.0, 0.0), C.OVERTAKING)
    assert throttle_and_mode(alongside)[1] == 1
    assert throttle_and_mode(alongside, emergency_m=12.5)[1] == 2
    close = _pilot_obs(0.0, stand_on, C.STAND_ON, (12.0, 8.0, -1.0, 0.0), C.OVERTAKING)
    assert throttle_and_mode(close, emergency_m=12.5)[1] == 1
    with pytest.raises(ValueError, match=r"ColregPilot.emergency_m=30.0 is invalid: metres in \(0, clear_m=25.0\]"):
        ColregPilot(4, True, 2, 120.0, 2.0, 4.0, 0.5, emergency_m=30.0)
    with pytest.raises(ValueError, match=r"ColregPilot.hold_slow=True is invalid without rule17_first=True"):
        ColregPilot(4, True, 2, 120.0, 2.0, 4.0, 0.5, hold_slow=True)


def test_a_pilot_with_band_courses_holds_a_stand_on_course_off_the_origin_within_the_band():
    """band_courses: standing on for a ship crossing from port while own ship overtakes one
    35 m ahead, 5 m to starboard (port), the late pilot's candidate grid (5 deg apart) leaves
    it the origin alone, and 5 more courses across the 4 deg band let it hold 4 deg to port
    (starboard), away from the ship ahead; passing widest the targets that ask for a
    give-way turn (hold_for_give_way) it also slows to the band's -15% there, where the
    widest pass of both ships is at +15%."""
    from usv_jax.agents.colreg_pilot import PILOTS, ColregPilot

    late = PILOTS["colreg_pilot_rule17_late"]

    def hold(side, **options):
        obs = _pilot_obs(0.0, (50.0, -50.0, -2.0, 2.0), C.STAND_ON, (35.0, 5.0 * side, -1.0, 0.0), C.OVERTAKING)
        carry, action = _pilot_act(obs, **(late | options))
        assert int(carry.mode[0]) == 2
        return round(float(np.degrees(carry.ref[0] - carry.origin[0])), 3), round(float(action[0, 0]) / 0.7, 4)

    assert hold(1)[0] == 0.0 and hold(-1)[0] == 0.0
    assert hold(1, band_courses=5)[0] == pytest.approx(-4.0)
    assert hold(-1, band_courses=5) == (pytest.approx(4.0), 1.15)
    assert hold(-1, band_courses=5, hold_for_give_way=True) == (pytest.approx(4.0), 0.85)
    with pytest.raises(ValueError, match=r"ColregPilot.band_courses=-1 is invalid"):
        ColregPilot(4, True, 2, 120.0, 2.0, 4.0, 0.5, band_courses=-1)
    with pytest.raises(ValueError, match=r"ColregPilot.hold_for_give_way=True is invalid without rule17_first"):
        ColregPilot(4, True, 2, 120.0, 2.0, 4.0, 0.5, hold_for_give_way=True)


def test_a_pilot_steering_a_course_sets_the_course_the_rudder_pilot_steers_for():
    from usv_jax.agents.colreg_pilot import ColregPilot
    from usv_jax.dynamics.actuators import COURSE_GAIN
    from usv_jax.env.usv_env import COURSE_RANGE

    def both(obs):
        actions = []
        for steering in ("rudder", "course"):
            pilot = ColregPilot(4, True, 2, 120.0, 2.0, 4.0, 0.5, cruise_throttle=0.7, steering=steering)
            actions.append(np.asarray(pilot.act(None, pilot.init_carry(1), obs, jnp.array([True]))[1][0]))
        return actions

    cases = {
        "goal 20 deg to starboard": (_pilot_obs(20.0), 20.0),
        "head-on, goal ahead": (_pilot_obs(0.0, (100.0, 0.0, -4.0, 0.0), C.HEAD_ON), 0.0),
        "stand-on, goal 10 deg to starboard": (_pilot_obs(10.0, (50.0, -50.0, -2.0, 2.0), C.STAND_ON), 10.0),
    }
    courses = {}
    for name, (obs, goal_deg) in cases.items():
        rudder, course = both(obs)
        assert course[0] == pytest.approx(rudder[0]), name  # the same propeller command
        # The env's autopilot (the same gains; no yaw rate here) turns the set course,
        # relative to the goal's bearing, into the rudder the rudder pilot commands.
        error = np.radians(goal_deg) + COURSE_RANGE * course[1]
        assert np.clip(COURSE_GAIN * error, -1.0, 1.0) == pytest.approx(rudder[1], abs=1e-5), name
        courses[name] = np.degrees(COURSE_RANGE * course[1])
    # Steering for the goal is course 0; giving way, a course at least 20 deg to starboard
    # of the heading (here the goal's bearing); standing on, the heading held: 10 deg to
    # port of the goal, within the 4 deg band.
    assert courses["goal 20 deg to starboard"] == pytest.approx(0.0, abs=1e-4)
    assert courses["head-on, goal ahead"] >= 20.0 - 1e-3
    assert abs(courses["stand-on, goal 10 deg to starboard"] + 10.0) <= 4.0 + 1e-3
    with pytest.raises(ValueError, match=r"ColregPilot.steering='tiller' is invalid"):
        ColregPilot(4, True, 2, 120.0, 2.0, 4.0, 0.5, steering="tiller")


def test_standing_on_reads_the_latched_stand_on_and_overtaken_encounters_of_seen_targets():
    """colreg_pilot.standing_on (the kickstarting loss's stand-on weight reads it): true
    where a seen target's latched encounter is stand-on or overtaken, in any slot, for a
    batch of any leading shape; None for an observation without encounter types."""
    from types import SimpleNamespace

    from usv_jax.agents.colreg_pilot import standing_on

    def layout(target_obs):
        lidar, pool = SimpleNamespace(n_rays=4), SimpleNamespace(n_polygons=2)
        return SimpleNamespace(obs_mode="ego", target_obs=target_obs, lidar=lidar, ray_velocity=True, pool=pool)

    near, far = (50.0, -50.0, -2.0, 2.0), (60.0, 60.0, -2.0, -2.0)
    cases = [
        (_pilot_obs(0.0, near, C.STAND_ON), True),
        (_pilot_obs(0.0, near, C.GIVE_WAY, far, C.HEAD_ON), False),
        (_pilot_obs(0.0, near, C.GIVE_WAY, far, C.OVERTAKEN), True),  # the second slot's
        (_pilot_obs(0.0, near, C.OVERTAKING), False),
        (_pilot_obs(0.0), False),
    ]
    obs = jnp.concatenate([o for o, _ in cases]).reshape(len(cases), 1, -1)  # [batch, time, obs]
    got = np.asarray(standing_on(layout("ais_encounter"))(obs))
    assert got.shape == (len(cases), 1)
    np.testing.assert_array_equal(got[:, 0], [want for _, want in cases])
    unseen = np.asarray(obs[0, 0]).copy()
    unseen[16] = 0.0  # the stand-on target no longer seen
    assert not bool(standing_on(layout("ais_encounter"))(jnp.asarray(unseen)))
    assert standing_on(layout("ais")) is None and standing_on(layout("none")) is None


def test_the_pilot_reads_a_target_list_with_the_heading_entry_alike():
    """target_obs="ais_encounter_heading" adds one entry per target slot and
    "ais_encounter_heading_cpa" three more and "..._extremis" one more; the pilot skips them
    and acts as on the list without them."""
    from usv_jax.agents.colreg_pilot import ColregPilot

    obs = _pilot_obs(10.0, (50.0, -50.0, -2.0, 2.0), C.STAND_ON, (60.0, 60.0, -2.0, -2.0), C.GIVE_WAY)
    blocks = np.asarray(obs[0, 16:]).reshape(2, 12)
    widened = np.concatenate([np.asarray(obs[0, :16]), np.concatenate([blocks, [[0.7], [-1.3]]], 1).ravel()])
    actions = []
    arpa_blocks = np.concatenate([blocks, [[0.7], [-1.3]], np.ones((2, 3))], 1)
    arpa = np.concatenate([np.asarray(obs[0, :16]), arpa_blocks.ravel()])
    switch = np.concatenate([np.asarray(obs[0, :16]), np.concatenate([arpa_blocks, [[1.0], [0.0]]], 1).ravel()])
    lists = (("ais_encounter", obs), ("ais_encounter_heading", jnp.asarray(widened)[None]))
    lists += (("ais_encounter_heading_cpa", jnp.asarray(arpa)[None]),)
    for target_obs, o in lists + (("ais_encounter_heading_cpa_extremis", jnp.asarray(switch)[None]),):
        pilot = ColregPilot(4, True, 2, 120.0, 2.0, 4.0, 0.5, cruise_throttle=0.7, target_obs=target_obs)
        actions.append(np.asarray(pilot.act(None, pilot.init_carry(1), o, jnp.array([True]))[1]))
    np.testing.assert_array_equal(actions[0], actions[1])
    np.testing.assert_array_equal(actions[0], actions[2])
    np.testing.assert_array_equal(actions[0], actions[3])
    with pytest.raises(ValueError, match=r"ColregPilot.target_obs='ais' is invalid"):
        ColregPilot(4, True, 2, 120.0, 2.0, 4.0, 0.5, target_obs="ais")


def test_the_violation_report_counts_episodes_that_stand_on_and_give_way_at_once(experiment):
    """The conflict count of experiments/colreg_pilot_tune.py (colreg_violations.py prints it
    too): an episode is a conflict when it latched a type that keeps course (stand-on,
    overtaken) and one that manoeuvres (head-on, give-way, overtaking); no-encounter entries
    and single-duty episodes are not."""
    report = experiment("colreg_pilot_tune")
    episodes = [
        {"types": ["stand_on", "give_way"], "passed": True, "compliant": True},
        {"types": ["overtaken", "head_on", "none"], "passed": True, "compliant": False},
        {"types": ["none", "stand_on", "overtaking"], "passed": False, "compliant": False},
        {"types": ["stand_on", "stand_on"], "passed": True, "compliant": True},
        {"types": ["give_way", "head_on", "none"], "passed": True, "compliant": True},
    ]
    assert report.conflicts(episodes) == {"episodes": 3, "passed": 2, "passed_and_compliant": 1}


def test_the_imazu_drift_reader_finds_where_a_stand_on_course_was_left(experiment):
    """experiments/imazu_stand_on_drift.py on hand-made tracks of Imazu case 4 (one target
    crossing from port: own ship stands on): a straight track holds the course (and meets
    the target: unsafe); one that turns 10 deg to starboard at 10 s, 61 m from it, has
    left its course there (Rule 17(a))."""
    drift = experiment("imazu_stand_on_drift")
    dt, t = 0.5, np.arange(200) * 0.5
    straight = np.stack([2.0 * t, 0.0 * t], -1)
    (line,) = drift.encounters(straight, 4, dt, C.ColregParams())
    assert line.startswith("target 0: stand_on from 0.0 s") and "unsafe" in line and "course left" not in line
    heading = np.where(t < 10.0, 0.0, np.radians(10.0))
    turned = np.cumsum(np.stack([2.0 * dt * np.cos(heading), 2.0 * dt * np.sin(heading)], -1), 0) - [2.0 * dt, 0.0]
    (line,) = drift.encounters(turned, 4, dt, C.ColregParams())
    assert "course_not_held" in line and "+10 deg" in line
    left_at = float(line.split("course left at ")[1].split(" s")[0])
    assert 9.0 <= left_at <= 10.5


def test_the_checkpoint_pick_takes_the_most_validation_passes_and_the_later_of_equals(experiment):
    """experiments/colreg_checkpoints.py's rule: per seed, the update with the most episodes
    passed and compliant summed over the validation suites; of equals the later one, so
    the final policy stays unless an earlier one is strictly better."""
    pick = experiment("colreg_checkpoints").picks

    def row(update, seed, suite, n):
        return {"update": update, "seed": seed, "suite": suite, "passed_and_compliant": n}

    rows = [
        row(16, 0, "a", 20), row(16, 0, "b", 10), row(32, 0, "a", 12), row(32, 0, "b", 18),
        row(48, 0, "a", 15), row(48, 0, "b", 10),
        row(16, 1, "a", 25), row(16, 1, "b", 26), row(32, 1, "a", 20), row(32, 1, "b", 20),
        row(48, 1, "a", 24), row(48, 1, "b", 20),
    ]  # fmt: skip
    assert pick(rows) == {
        0: {"update": 32, "validation": 30, "final_update": 48, "final_validation": 25},
        1: {"update": 16, "validation": 51, "final_update": 48, "final_validation": 44},
    }
    tie = [row(16, 0, "a", 30), row(32, 0, "a", 30)]
    assert pick(tie)[0]["update"] == 32
