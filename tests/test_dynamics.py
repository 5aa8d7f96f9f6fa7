"""MMG dynamics against published manoeuvring results and physical invariants."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from usv_jax.dynamics import Disturbance, VesselState, maneuvers, presets, vessel_step


@pytest.fixture(scope="module")
def kvlcc2():
    return presets.kvlcc2_l7()


@pytest.fixture(scope="module")
def turn35(kvlcc2):
    return maneuvers.turning_circle(kvlcc2, 35.0)


def test_kvlcc2_turning_circle_in_published_band(turn35):
    # Yasukawa & Yoshimura (2015) and the SIMMAN free-running tests of KVLCC2 at 35 deg:
    # advance about 3.1 L and tactical diameter about 3.1-3.3 L.
    assert 2.7 < turn35["advance_over_L"] < 3.5
    assert 2.7 < turn35["tactical_diameter_over_L"] < 3.6
    assert 0.2 < turn35["steady_speed_ratio"] < 0.6  # strong speed loss in a hard turn


def test_turning_is_symmetric_enough(kvlcc2, turn35):
    port = maneuvers.turning_circle(kvlcc2, -35.0)
    assert port["advance_over_L"] == pytest.approx(turn35["advance_over_L"], rel=0.1)
    assert port["tactical_diameter_over_L"] > 0


@pytest.mark.parametrize("angle", [10.0, 20.0])
def test_zigzag_overshoots_positive_and_plausible(kvlcc2, angle):
    z = maneuvers.zigzag(kvlcc2, angle)
    # KVLCC2 model tests: 10/10 about 5-8 deg first, 20/20 about 10-15 deg.
    assert 1.0 < z["first_overshoot_deg"] < 2.0 * angle
    assert 1.0 < z["second_overshoot_deg"] < 2.0 * angle


def test_self_propulsion_is_solved_and_holds_speed(kvlcc2):
    n = float(maneuvers.self_propulsion_rps(kvlcc2))
    # ShipMMG's hard-coded 17.95 rps is known to accelerate the model (reference §1.4).
    assert 8.0 < n < 16.0
    from usv_jax.dynamics import mmg

    X = float(mmg.total_forces(jnp.float32(kvlcc2.design_speed), 0.0, 0.0, n, 0.0, kvlcc2)[0])
    assert abs(X) < 0.05
    # Hold the command that keeps n: normalised command n / n_max.
    s = VesselState.create(u=kvlcc2.design_speed, n=n)
    step = jax.jit(lambda s: vessel_step(s, jnp.array([n / kvlcc2.n_max, 0.0]), kvlcc2, Disturbance(), 0.5, 2))
    for _ in range(240):
        s = step(s)
    assert float(s.u) == pytest.approx(kvlcc2.design_speed, rel=0.01)
    assert abs(float(s.y)) < 0.5 and abs(float(s.psi)) < 1e-3


def _simulate(p, command, dist, seconds, dt=0.5, start=None):
    s = start or VesselState.create()
    cmd = jnp.asarray(command, jnp.float32)

    def body(s, _):
        s = vessel_step(s, cmd, p, dist, dt, 2)
        return s, jnp.stack([s.x, s.y, s.psi, s.u, s.v, s.r, s.n, s.delta])

    s, traj = jax.jit(lambda s: jax.lax.scan(body, s, None, length=int(seconds / dt)))(s)
    return s, np.asarray(traj)


def test_current_carries_an_unpowered_boat():
    p = presets.small_usv()
    # Air moving with the water: no apparent wind, so the boat drifts exactly with the current.
    dist = Disturbance(current_x=0.3, current_y=-0.2, wind_x=0.3, wind_y=-0.2)
    s, traj = _simulate(p, [0.0, 0.0], dist, 100.0)
    assert float(s.x) == pytest.approx(30.0, abs=0.01)
    assert float(s.y) == pytest.approx(-20.0, abs=0.01)
    assert abs(float(s.u)) < 1e-5 and abs(float(s.v)) < 1e-5  # at rest relative to the water
    # Still air: the superstructure's air drag makes it lag the current slightly.
    s, _ = _simulate(p, [0.0, 0.0], Disturbance(current_x=0.3, current_y=-0.2), 100.0)
    assert 29.0 < float(s.x) < 30.0 and -20.0 < float(s.y) < -19.0


def test_headwind_slows_and_beam_wind_pushes_downwind():
    p = presets.small_usv()
    start = VesselState.create(u=2.0, n=35.0)
    calm, _ = _simulate(p, [0.7, 0.0], Disturbance(), 60.0, start=start)
    head, _ = _simulate(p, [0.7, 0.0], Disturbance(wind_x=-15.0), 60.0, start=start)
    assert float(head.x) < float(calm.x) - 0.5
    # An unpowered boat at rest in a beam wind blowing towards -y drifts that way.  (Under
    # way and without rudder it turns into the wind instead: the hull's Munk moment.)
    beam, _ = _simulate(p, [0.0, 0.0], Disturbance(wind_y=-15.0), 60.0)
    assert float(beam.y) < -1.0


@pytest.mark.parametrize("preset", ["small_usv", "kvlcc2_l7"])
@pytest.mark.parametrize("command", [[0.0, 0.0], [-1.0, 0.0], [1.0, 1.0], [-1.0, -1.0], [0.0, 1.0]])
def test_ten_minutes_of_extreme_commands_stay_finite(preset, command):
    p = presets.get(preset)
    dist = Disturbance(current_x=0.2, wind_y=8.0, wave_amplitude=0.05, wave_direction=1.0)
    _, traj = _simulate(p, command, dist, 600.0)
    assert np.all(np.isfinite(traj))
    assert np.all(np.abs(traj[:, 3:5]) < 10.0)  # no runaway velocities


def test_full_astern_goes_backwards():
    p = presets.small_usv()
    s, _ = _simulate(p, [-1.0, 0.0], Disturbance(), 60.0)
    assert float(s.x) < -5.0 and float(s.u) < 0.0


def test_rudder_and_propeller_respect_rate_limits():
    p = presets.small_usv()
    _, traj = _simulate(p, [1.0, 1.0], Disturbance(), 5.0, dt=0.25)
    ddelta = np.diff(np.concatenate([[0.0], traj[:, 7]])) / 0.25
    dn = np.diff(np.concatenate([[0.0], traj[:, 6]])) / 0.25
    assert np.all(np.abs(ddelta) <= p.delta_rate * 1.0001)
    assert np.all(np.abs(dn) <= p.n_rate * 1.0001)
    assert np.max(traj[:, 7]) == pytest.approx(p.delta_max, rel=1e-5)


@pytest.mark.parametrize(
    "field,value",
    [("L", -1.0), ("displacement", 0.0), ("w_P0", 1.5), ("n_min", 3.0), ("N_r", float("nan")), ("delta_rate", -0.1)],
)
def test_bad_vessel_params_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        presets.small_usv().replace(**{field: value})


def test_bad_disturbance_raises():
    with pytest.raises(ValueError, match="wave_amplitude"):
        Disturbance(wave_amplitude=-1.0)
    with pytest.raises(ValueError, match="current_x"):
        Disturbance(current_x=float("nan"))
    with pytest.raises(ValueError, match="rudder_deg"):
        maneuvers.turning_circle(presets.kvlcc2_l7(), 0.0)
    with pytest.raises(ValueError, match="preset"):
        presets.get("titanic")
