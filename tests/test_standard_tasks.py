"""The learners on the field's standard tasks, through ``from_gymnax``: the adapter's
semantics, then SAC, PPO and A2C on gymnax's ``Pendulum-v1`` (200-step episodes, torque
in [-2, 2]; a random or idle policy scores about -1,200).

Published reference returns (rl-baselines3-zoo ``benchmark.md``, one trained agent each,
deterministic evaluation over 750 episodes): SAC -157.0 +- 88.7 after 20k steps, PPO
-172.2 +- 104.2 after 100k steps, A2C -163.0 +- 103.2 after 1M steps.  Our learners get
more steps (many boats per update, fewer gradient steps per env step than SB3's one
environment): SAC 48k steps, PPO 328k, A2C 400k; SAC and PPO must then score within one
published standard deviation of those means, A2C must improve clearly.  The recipes are
each preset with the task's own discount, reward scale and boat count, and 64 x 64
networks (SB3's defaults for PPO and A2C) so that the tests stay cheap.
"""

import gymnax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from usv_jax.agents import registry
from usv_jax.agents.common import greedy_returns, make_train
from usv_jax.env.wrappers import from_gymnax

EPISODE = 200  # Pendulum-v1's max_steps_in_episode


@pytest.fixture(scope="module")
def pendulum():
    env, env_params = gymnax.make("Pendulum-v1")
    return from_gymnax(env, env_params), env_params


def test_time_limit_is_a_truncation_with_the_last_observation_kept(pendulum):
    env, params = pendulum
    obs, state = env.reset_batch(jax.random.key(0), 3, params)
    step = jax.jit(env.step_batch)
    total = np.zeros(3)
    for t in range(EPISODE):
        prev = obs
        obs, state, reward, terminated, truncated, info = step(jax.random.key(t), state, jnp.zeros((3, 1)), params)
        total += np.asarray(reward)
        assert not np.any(np.asarray(terminated))
        assert bool(np.all(np.asarray(truncated))) == (t == EPISODE - 1)
    assert np.all(np.asarray(info["done"]))
    np.testing.assert_allclose(np.asarray(info["episode_return"]), total, rtol=1e-5)
    np.testing.assert_array_equal(np.asarray(info["episode_length"]), EPISODE)
    # final_obs continues the ended episode (|theta_dot| changes by at most 15 dt), while
    # obs already belongs to the next one; the counters start again.
    assert not np.allclose(np.asarray(info["final_obs"]), np.asarray(obs))
    assert np.all(np.abs(np.asarray(info["final_obs"])[:, 2] - np.asarray(prev)[:, 2]) < 1.0)
    np.testing.assert_array_equal(np.asarray(state.episode_length), 0)


def test_actions_map_onto_the_box_and_state_types_stay_fixed(pendulum):
    env, params = pendulum
    obs, state = env.reset(jax.random.key(0), params)
    _, after, *_ = env.step(jax.random.key(1), state, jnp.array([1.0]), params)
    assert float(after.env_state.last_u) == pytest.approx(2.0)  # +1 -> the max torque
    _, after, *_ = env.step(jax.random.key(1), state, jnp.array([-0.5]), params)
    assert float(after.env_state.last_u) == pytest.approx(-1.0)
    # A leaf whose dtype or weak type changed after a step would recompile every chunk.
    kinds = lambda s: [(x.dtype, x.weak_type) for x in jax.tree.leaves(jax.eval_shape(lambda: s))]  # noqa: E731
    assert kinds(state) == kinds(after)
    assert env.observation_size == 3 and env.action_size == 1


def test_a_discrete_env_is_refused_by_name():
    env, params = gymnax.make("CartPole-v1")
    with pytest.raises(ValueError, match="CartPole-v1.*only continuous Box"):
        from_gymnax(env, params)


def _train_and_score(pendulum, algo_name: str, **changes):
    env, params = pendulum
    spec = registry.spec(algo_name)
    algo = spec.make_algorithm(registry.agent_config(algo_name, **changes), env, params)
    state, metrics = jax.jit(make_train(algo))(jax.random.key(0))
    before = jax.jit(lambda p: greedy_returns(algo, p, env, params, jax.random.key(1), 128, EPISODE))
    score = float(np.mean(before(algo.params_of(state))))
    start = float(np.mean(before(algo.params_of(jax.jit(algo.init)(jax.random.key(0))))))
    return start, score, metrics


def test_sac_swings_up_the_pendulum(pendulum):
    start, score, m = _train_and_score(
        pendulum,
        "sac",
        num_boats=8,
        total_steps=48_000,
        learning_starts=1024,
        batch_size=256,
        hidden=(64, 64),
        lr=1e-3,
        reward_scale=1.0,  # Pendulum pays -16..0 per step; SB3's temperature starts at 1
        init_alpha=1.0,
    )
    assert start < -900.0
    assert score >= -157.0 - 88.7, (start, score)
    assert int(m["grad_steps"][-1]) == 6000 - 1024 // 8 + 1 and float(m["replay_ratio"][-1]) == 32.0


def test_ppo_swings_up_the_pendulum(pendulum):
    start, score, _ = _train_and_score(
        pendulum,
        "ppo",
        num_boats=32,
        rollout_len=128,
        total_steps=327_680,
        epochs=10,
        minibatches=8,
        gamma=0.9,  # rl-zoo's Pendulum setting
        lr=1e-3,
        reward_scale=0.1,
        hidden=(64, 64),
    )
    assert start < -900.0
    assert score >= -172.2 - 104.2, (start, score)


def test_a2c_improves_the_pendulum_clearly(pendulum):
    start, score, _ = _train_and_score(
        pendulum, "a2c", num_boats=16, total_steps=400_000, gamma=0.9, reward_scale=0.1, hidden=(64, 64)
    )
    assert score >= start + 400.0, (start, score)
