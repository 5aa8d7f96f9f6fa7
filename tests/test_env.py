"""USVEnv semantics: reset/step API, termination vs truncation, auto-reset, rewards, vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from usv_jax import EnvParams, USVEnv
from usv_jax.dynamics import Disturbance
from usv_jax.env.cue_memory import CueMemoryEnv
from usv_jax.env.reward import TERMS, RewardParams


@pytest.fixture(scope="module")
def env():
    return USVEnv("paper_simple", pool_size=8)


@pytest.fixture(scope="module")
def step(env):
    return jax.jit(env.step)


@pytest.fixture(scope="module")
def reset(env):
    return jax.jit(env.reset)


def _place(state, x, y, psi=0.0):
    """Teleport the boat (keeping the progress term consistent with the new position)."""
    d = jnp.linalg.norm(state.goal - jnp.array([x, y], jnp.float32))
    return state.replace(
        vessel=state.vessel.replace(x=jnp.float32(x), y=jnp.float32(y), psi=jnp.float32(psi)), goal_distance=d
    )


def test_reset_and_step_shapes(env, reset, step):
    params = env.default_params
    obs, state = reset(jax.random.key(0), params)
    assert obs.shape == (env.observation_size,) == (188,) and obs.dtype == jnp.float32
    obs2, state2, r, term, trunc, info = step(jax.random.key(1), state, jnp.array([1.0, 0.0]), params)
    assert obs2.shape == obs.shape and r.shape == () and term.dtype == jnp.bool_
    assert set(info["reward_terms"]) == set(TERMS)
    assert int(state2.step) == 1 and float(info["path_length"]) >= 0.0


def test_collision_terminates_and_auto_resets_with_final_obs(env, reset, step):
    params = env.default_params
    obs, state = reset(jax.random.key(0), params)
    sc = env.scenarios[int(state.scenario_index)]
    island = np.asarray(sc.polygons[0]).mean(0)  # inside the first island
    state = _place(state, island[0], island[1])
    obs2, state2, r, term, trunc, info = step(jax.random.key(1), state, jnp.zeros(2), params)
    assert bool(term) and not bool(trunc) and bool(info["collision"]) and not bool(info["success"])
    assert float(info["reward_terms"]["collision"]) == -1.0
    assert float(r) < -50.0
    # Auto-reset: a fresh episode, and the final observation is the collided one.
    assert int(state2.step) == 0 and float(state2.episode_return) == 0.0
    assert not np.allclose(np.asarray(obs2), np.asarray(info["final_obs"]))
    assert np.all(np.asarray(info["final_obs"])[8:] == 1.0)  # inside an island: every ray reads 0 m


def test_success_within_radius(env, reset, step):
    params = env.default_params
    obs, state = reset(jax.random.key(0), params)
    g = np.asarray(state.goal)
    state = _place(state, g[0] - 5.0, g[1])
    *_, r, term, trunc, info = step(jax.random.key(1), state, jnp.zeros(2), params)
    assert bool(term) and bool(info["success"]) and float(info["reward_terms"]["end"]) == 1.0


def test_leaving_the_area_terminates(env, reset, step):
    params = env.default_params
    obs, state = reset(jax.random.key(0), params)
    state = _place(state, float(state.area[0]) - 5.0, 0.0)
    *_, term, trunc, info = step(jax.random.key(1), state, jnp.zeros(2), params)
    assert bool(term) and bool(info["out_of_area"]) and not bool(info["collision"])


def test_time_limit_truncates_not_terminates(env, reset):
    params = env.default_params.replace(max_steps=3)
    step = jax.jit(env.step)
    obs, state = reset(jax.random.key(0), params)
    flags = []
    for i in range(3):
        obs, state, r, term, trunc, info = step(jax.random.key(i), state, jnp.array([0.2, 0.0]), params)
        flags.append((bool(term), bool(trunc)))
    assert flags == [(False, False), (False, False), (False, True)]
    assert int(info["episode_length"]) == 3 and int(state.step) == 0


def test_reward_is_the_weighted_sum_of_its_terms(env, reset, step):
    params = env.default_params
    obs, state = reset(jax.random.key(0), params)
    obs, state, r, *_, info = step(jax.random.key(1), state, jnp.array([1.0, 0.3]), params)
    w = params.reward
    total = sum(getattr(w, k) * float(info["reward_terms"][k]) for k in TERMS)
    assert float(r) == pytest.approx(total, rel=1e-5)
    # Progress: positive when heading at the goal under power.
    assert float(info["reward_terms"]["time"]) == -1.0


def test_inverse_distance_mode_and_paper_observation():
    env = USVEnv("paper_simple", pool_size=2, obs_mode="paper", distance_mode="inverse")
    params = env.default_params
    obs, state = env.reset(jax.random.key(0), params)
    assert obs.shape == (190,)
    obs, state, r, *_, info = env.step(jax.random.key(1), state, jnp.ones(2), params)
    d = float(jnp.linalg.norm(state.goal - jnp.stack([state.vessel.x, state.vessel.y])))
    assert float(info["reward_terms"]["distance"]) == pytest.approx(1.0 / d, rel=1e-4)
    rays = np.asarray(obs)[10:]
    assert np.all((rays == -1.0) | ((rays >= 0.0) & (rays <= 1.0)))


def test_4096_boats_under_jit_vmap_without_nan():
    env = USVEnv("paper_complex", pool_size=16)
    params = env.default_params
    B = 4096

    @jax.jit
    def run(key):
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, B), params)

        def body(c, k):
            obs, state = c
            ka, ks = jax.random.split(k)
            a = jax.random.uniform(ka, (B, 2), minval=-1, maxval=1)
            obs, state, r, te, tr, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(ks, B), state, a, params
            )
            return (obs, state), (jnp.all(jnp.isfinite(obs)) & jnp.all(jnp.isfinite(r)), jnp.sum(info["done"]))

        _, (finite, dones) = jax.lax.scan(body, (obs, state), jax.random.split(key, 5))
        return finite, dones

    finite, dones = run(jax.random.key(0))
    assert bool(jnp.all(finite))


def test_vmap_over_params_gives_each_boat_its_current(env):
    params = env.default_params
    currents = jnp.array([0.0, 0.5])
    batched = jax.vmap(lambda c: params.replace(disturbance=Disturbance(current_x=c, current_y=0.0)))(currents)
    obs, state = jax.vmap(env.reset_to, in_axes=(None, 0))(0, batched)
    step = jax.jit(jax.vmap(env.step))
    for i in range(10):
        obs, state, *_ = step(jax.random.split(jax.random.key(i), 2), state, jnp.zeros((2, 2)), batched)
    x = np.asarray(state.vessel.x)
    assert x[1] - x[0] == pytest.approx(0.5 * 10 * 0.5, rel=0.05)


def test_keys_give_different_scenarios_and_same_key_same_episode(env, reset):
    idx = {int(reset(jax.random.key(i), env.default_params)[1].scenario_index) for i in range(20)}
    assert len(idx) > 3
    a = reset(jax.random.key(5), env.default_params)[0]
    b = reset(jax.random.key(5), env.default_params)[0]
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize(
    "kw,field",
    [
        ({"dt": 0.0}, "dt"),
        ({"max_steps": 0}, "max_steps"),
        ({"success_radius": -1.0}, "success_radius"),
        ({"substeps": 0}, "substeps"),
        ({"drift_radius": float("nan")}, "drift_radius"),
    ],
)
def test_bad_env_params_raise(kw, field):
    with pytest.raises(ValueError, match=field):
        EnvParams(**kw)


def test_bad_env_construction_raises():
    with pytest.raises(ValueError, match="scenario"):
        USVEnv("nowhere")
    with pytest.raises(ValueError, match="obs_mode"):
        USVEnv("open_water", pool_size=1, obs_mode="pixels")
    with pytest.raises(ValueError, match="held out"):
        USVEnv("open_water", scenario_seeds=[1_000_000])
    with pytest.raises(ValueError, match="held out for validation"):
        USVEnv("open_water", scenario_seeds=[900_000])  # the validation suites' first seed
    with pytest.raises(ValueError, match="n_rays"):
        USVEnv("open_water", pool_size=1, n_rays=0)
    with pytest.raises(ValueError, match="distance_mode"):
        RewardParams(distance_mode="euclid")
    with pytest.raises(ValueError, match=r"RewardParams.stand_on_cap=0.0 is invalid"):
        RewardParams(stand_on_cap=0.0)
    with pytest.raises(ValueError, match=r"USVEnv.steering='wheel' is invalid: choose one of \('rudder', 'course'\)"):
        USVEnv("open_water", pool_size=1, steering="wheel")
    with pytest.raises(ValueError, match=r"USVEnv.course_range_deg=0.0 is invalid: degrees in \(0, 180\]"):
        USVEnv("open_water", pool_size=1, steering="course", course_range_deg=0.0)


def test_course_steering_settles_on_the_set_course_from_the_goal_bearing():
    """steering="course": the action's second entry is a course relative to the goal's
    bearing (+1 = ``course_range_deg`` to starboard, here 120 deg), which the autopilot
    reaches from a start up to 90 deg off and then holds; rudder steering with the same
    constant action circles."""
    from usv_jax.world.colreg import wrap

    kw = dict(pool_size=4, n_rays=8, start_speed=2.0)
    course_env = USVEnv("open_water", steering="course", course_range_deg=120.0, **kw)
    rudder_env = USVEnv("open_water", **kw)
    assert course_env.course_range == pytest.approx(np.radians(120.0))

    def errors(env, setting, seed):
        def body(state, k):
            _, state, _, _, _, _ = env.step(k, state, jnp.array([0.5, setting]))
            v = state.vessel
            bearing = jnp.arctan2(state.goal[1] - v.y, state.goal[0] - v.x)
            return state, wrap(v.psi - bearing - setting * course_env.course_range)

        _, state = env.reset(jax.random.key(seed))
        return jnp.degrees(jax.lax.scan(body, state, jax.random.split(jax.random.key(seed), 60))[1])

    run = jax.jit(jax.vmap(errors, in_axes=(None, 0, 0)), static_argnums=0)
    settings = jnp.array([0.0, 0.2, -0.3, 0.0])
    err = np.asarray(run(course_env, settings, jnp.arange(4)))
    assert np.abs(err[:, 40:]).max() < 2.0, err[:, 40:]  # settled within 20 s and held
    drift = np.asarray(run(rudder_env, settings, jnp.arange(4)))
    assert np.abs(drift[1:3, 40:]).max() > 20.0  # a constant rudder does not hold a course


def test_lidar_noise_and_dropout_corrupt_the_step_readings():
    kw = dict(pool_size=2, n_rays=90)
    clean, noisy = USVEnv("paper_complex", **kw), USVEnv("paper_complex", lidar_noise_std=0.5, lidar_dropout=0.2, **kw)
    obs, state = jax.jit(clean.reset_batch, static_argnums=1)(jax.random.key(0), 64)
    action = jnp.tile(jnp.array([0.5, 0.0]), (64, 1))
    key = jax.random.key(1)
    # The corruption touches the observation only, never the dynamics.
    o_clean, s_clean = jax.jit(clean.step_batch)(key, state, action)[:2]
    o_noisy, s_noisy = jax.jit(noisy.step_batch)(key, state, action)[:2]
    np.testing.assert_array_equal(np.asarray(s_clean.vessel.x), np.asarray(s_noisy.vessel.x))
    closeness_clean, closeness_noisy = np.asarray(o_clean[:, 8:]), np.asarray(o_noisy[:, 8:])
    hit = closeness_clean > 0
    dropped = hit & (closeness_noisy == 0)
    assert hit.sum() > 150, "the scenes must put obstacles in view"
    assert 0.05 < dropped.sum() / hit.sum() < 0.4  # about 20% of the returns vanish
    kept = hit & ~dropped
    err_m = (closeness_clean[kept] - closeness_noisy[kept]) * 50.0  # closeness = 1 - d / 50 m
    assert 0.3 < err_m.std() < 0.7 and abs(err_m.mean()) < 0.2
    with pytest.raises(ValueError, match="lidar_dropout"):
        USVEnv("open_water", pool_size=1, lidar_dropout=1.0)
    with pytest.raises(ValueError, match="lidar_noise_std"):
        USVEnv("open_water", pool_size=1, lidar_noise_std=-1.0)


def test_random_current_is_unobserved_drawn_per_episode_and_fixed_per_scenario_in_evaluation():
    env = USVEnv("open_water", pool_size=4, n_rays=16, random_current=(0.3, 1.0))
    _, states = jax.jit(env.reset_batch, static_argnums=1)(jax.random.key(0), 256)
    speed = np.linalg.norm(np.asarray(states.current), axis=1)
    assert 0.3 <= speed.min() and speed.max() <= 1.0 and speed.std() > 0.1
    angles = np.arctan2(*np.asarray(states.current).T[::-1])
    assert np.histogram(angles, bins=4, range=(-np.pi, np.pi))[0].min() > 30  # every direction
    (_, a), (_, b) = env.reset_to(2), env.reset_to(2)
    np.testing.assert_array_equal(np.asarray(a.current), np.asarray(b.current))
    assert not np.allclose(np.asarray(env.reset_to(1)[1].current), np.asarray(a.current))
    # The current moves the boat over ground but not through the water, which is what the
    # observation shows: same observation of an idle boat, a different position.
    calm = USVEnv("open_water", pool_size=4, n_rays=16)
    o_calm, s_calm = calm.reset_to(2)
    o, s = env.reset_to(2)
    # Jitted: op by op, 20 steps of the env cost more than compiling it.
    calm_step, step = jax.jit(calm.step), jax.jit(env.step)
    for t in range(20):
        o_calm, s_calm, *_ = calm_step(jax.random.key(t), s_calm, jnp.zeros(2))
        o, s, *_ = step(jax.random.key(t), s, jnp.zeros(2))
    moved = np.hypot(float(s.vessel.x - s_calm.vessel.x), float(s.vessel.y - s_calm.vessel.y))
    assert moved == pytest.approx(20 * 0.5 * float(np.linalg.norm(a.current)), rel=0.05)
    # u, v, r, n, delta / their scales: the relative-velocity MMG terms leave a trace < 0.003
    np.testing.assert_allclose(np.asarray(o[3:8]), np.asarray(o_calm[3:8]), atol=0.01)
    with pytest.raises(ValueError, match="random_current"):
        USVEnv("open_water", pool_size=1, random_current=(1.0, 0.5))


def test_lidar_blackouts_blank_every_ray_for_runs_of_the_given_length():
    kw = dict(pool_size=2, n_rays=90)
    env = USVEnv("paper_complex", lidar_blackout_rate=0.05, lidar_blackout_steps=(10, 30), **kw)
    obs, state = jax.jit(env.reset_batch, static_argnums=1)(jax.random.key(0), 32)
    step = jax.jit(env.step_batch)
    dark, left = [], []
    for t in range(120):
        obs, state, *_ = step(jax.random.key(t), state, jnp.tile(jnp.array([0.0, 0.0]), (32, 1)))
        dark.append(np.all(np.asarray(obs[:, 8:]) == 0, axis=1))
        left.append(np.asarray(state.blackout_left))
    dark, left = np.array(dark), np.array(left)
    # An idle boat at the start sees its scene (the scenes put obstacles in view), so a
    # dark reading is a blackout.  ``left`` is the count of dark steps still to come after
    # this one: a blackout of L steps starts at L - 1 and ends on the step after a 1.
    assert not np.all(dark) and dark.mean() > 0.2
    prev = np.vstack([np.zeros((1, 32), int), left[:-1]])
    started = left > np.maximum(prev - 1, 0)
    lengths = left[started] + 1
    assert lengths.size > 20 and lengths.min() >= 10 and lengths.max() <= 30
    np.testing.assert_array_equal(dark, (left > 0) | (prev == 1) | (started & (left == 0)))
    with pytest.raises(ValueError, match="lidar_blackout_steps"):
        USVEnv("open_water", pool_size=1, lidar_blackout_steps=(0, 5))


def test_gymnasium_vector_env_steps_all_boats():
    gym = pytest.importorskip("gymnasium")
    from usv_jax.env.wrappers import GymnasiumVectorEnv

    env = USVEnv("open_water", pool_size=4)
    venv = GymnasiumVectorEnv(env, env.default_params.replace(max_steps=5), num_envs=3, seed=0)
    assert isinstance(venv, gym.vector.VectorEnv)
    obs, info = venv.reset(seed=1)
    assert obs.shape == (3, env.observation_size)
    for _ in range(5):
        obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
    assert rew.shape == (3,) and np.all(trunc | term) and infos["_final_obs"].all()
    assert infos["final_obs"].shape == obs.shape


def test_cue_memory_env_shows_the_cue_once_and_pays_at_the_query():
    env = CueMemoryEnv(delay=3)
    obs, state = env.reset_batch(jax.random.key(0), 64)
    cue = np.asarray(obs[:, 0])
    assert set(np.unique(cue)) == {-1.0, 1.0}
    answer = jnp.asarray(cue)[:, None] * jnp.where(jnp.arange(64) < 32, 1.0, -1.0)[:, None]  # half right
    for t in range(1, 4):
        obs, state, reward, term, trunc, info = env.step_batch(jax.random.key(t), state, answer)
        assert not np.any(term) and np.all(reward == 0.0) and np.all(obs[:, 0] == 0.0)
        assert np.all(obs[:, 2] == (1.0 if t == 3 else 0.0))
    obs, state, reward, term, trunc, info = env.step_batch(jax.random.key(9), state, answer)
    assert np.all(term) and not np.any(trunc)
    np.testing.assert_array_equal(reward, np.where(np.arange(64) < 32, 1.0, -1.0))
    np.testing.assert_array_equal(info["success"], np.arange(64) < 32)
    assert np.all(np.abs(obs[:, 0]) == 1.0) and np.all(state.step == 0)  # auto-reset to a new cue
    with pytest.raises(ValueError, match="CueMemoryEnv.delay"):
        CueMemoryEnv(delay=0)


def test_bad_actions_and_indices_are_refused_or_end_the_episode():
    from usv_jax.sensors.lidar import LidarParams

    env = USVEnv("open_water", pool_size=2, n_rays=8)
    params = env.default_params
    _, state = env.reset_to(1, params)
    step = jax.jit(env.step)
    for bad in (jnp.array([jnp.nan, 0.0]), jnp.array([0.5, jnp.inf])):
        obs, nxt, reward, terminated, truncated, info = step(jax.random.key(0), state, bad, params)
        assert bool(terminated) and bool(info["invalid_action"]) and not bool(truncated)
        assert np.isfinite(float(reward)) and np.all(np.isfinite(np.asarray(obs)))
        assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(nxt.vessel))
    _, _, _, terminated, _, info = step(jax.random.key(0), state, jnp.array([0.5, 0.1]), params)
    assert not bool(terminated) and not bool(info["invalid_action"])
    with pytest.raises(ValueError, match=r"action has shape \(1,\)"):
        env.step(jax.random.key(0), state, jnp.array([1.0]), params)
    for index in (2, -1, 0.5):
        with pytest.raises(ValueError, match="index"):
            env.reset_to(index, params)
    angles = np.degrees(np.asarray(LidarParams(n_rays=4, fov_deg=360.0).angles()))
    np.testing.assert_allclose(angles, [-180.0, -90.0, 0.0, 90.0], atol=1e-4)  # no duplicate at +180
    np.testing.assert_allclose(
        np.degrees(np.asarray(LidarParams(n_rays=3, fov_deg=180.0).angles())), [-90.0, 0.0, 90.0], atol=1e-4
    )
