"""Imitation from demonstrations labelled once (usv_jax.training.imitation): what the
labeller records, who sails, and a recurrent student that learns a known pilot."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from usv_jax.agents.plan_teacher import seek_and_damp

CRUISE = 0.7


class Seeker:
    """A stateless pilot whose answer is known: cruise propeller, rudder for the goal."""

    def init_carry(self, n):
        return jnp.zeros((n,))

    def act(self, params, carry, obs, reset, env_state=None):
        seek, _ = seek_and_damp(jnp.arctan2(obs[:, 2], obs[:, 1]), obs[:, 5])
        return carry, jnp.stack([jnp.full_like(seek, CRUISE), seek], -1)


@pytest.fixture(scope="module")
def setting():
    from usv_jax import USVEnv

    env = USVEnv("paper_simple", pool_size=4, n_rays=8)
    return env, env.default_params.replace(max_steps=300)


@pytest.fixture(scope="module")
def teacher_episodes(setting):
    from usv_jax import evaluation

    env, params = setting
    (ep,) = evaluation.evaluate_params(Seeker(), {"unused": jnp.zeros((1, 1))}, env, params, 4)
    return ep


@pytest.fixture(scope="module")
def demos(setting):
    from usv_jax.training import imitation

    env, params = setting
    return imitation.label_episodes(env, params, Seeker(), np.arange(4), jax.random.key(0))


def test_the_teachers_own_demonstrations_are_its_episodes_labelled_with_its_actions(demos, teacher_episodes):
    teacher = Seeker()
    # Labels are the teacher's action on each recorded observation.
    _, again = teacher.act(None, None, jnp.asarray(demos.obs.reshape(-1, demos.obs.shape[-1])), None)
    np.testing.assert_allclose(demos.action.reshape(-1, 2), np.asarray(again), atol=1e-6)
    # One episode per boat: it starts at the first step, and its steps are those the
    # evaluator counts for the same pilot on the same scenarios.
    assert demos.reset[0].all() and not (demos.reset[1:] & demos.valid[1:]).any()
    np.testing.assert_array_equal(demos.valid.sum(0), teacher_episodes["steps"].astype(int))
    assert (np.diff(demos.valid.astype(int), axis=0) <= 0).all()  # contiguous from the start


def test_in_a_dagger_round_the_student_sails_and_the_teacher_labels_its_states(setting, demos):
    from usv_jax.training import imitation

    env, params = setting
    hard_port = (
        lambda p, c, obs, reset: (c, jnp.tile(jnp.array([CRUISE, -1.0]), (obs.shape[0], 1))),
        Seeker().init_carry,
    )
    d = imitation.label_episodes(env, params, Seeker(), np.arange(4), jax.random.key(0), student=hard_port)
    assert not np.allclose(d.obs[5:20], demos.obs[5:20])  # another track than the teacher's
    _, again = Seeker().act(None, None, jnp.asarray(d.obs.reshape(-1, d.obs.shape[-1])), None)
    np.testing.assert_allclose(d.action.reshape(-1, 2), np.asarray(again), atol=1e-6)
    # Circling to port, the goal swings to starboard: the teacher asks for starboard rudder.
    assert (d.action[10:40, :, 1][d.valid[10:40]] > 0.5).mean() > 0.5
    both = demos.concatenate(d)
    assert both.obs.shape[1] == 8 and both.steps == demos.steps + d.steps


def test_a_recurrent_student_fitted_to_the_demonstrations_and_then_to_its_own_states_sails_like_its_teacher(
    setting, demos
):
    from usv_jax import evaluation
    from usv_jax.agents.networks import build_actor_critic, policy_of
    from usv_jax.training import imitation

    env, params = setting
    net = build_actor_critic("lstm", env.action_size, env.observation_size, (32,), 1, 32, 16, 4, -0.5)
    policy = policy_of(net)

    class Student:
        init_carry = staticmethod(policy.initial_carry)

        @staticmethod
        def act(params, carry, obs, reset):
            carry, pi, _ = policy.step(params, carry, obs, reset)
            return carry, pi.mode()

    def on_its_own_states(p):
        """(the student's episodes labelled by the teacher, its mean |action error| there)."""
        d = imitation.label_episodes(
            env,
            params,
            Seeker(),
            np.arange(4),
            jax.random.key(0),
            student=(Student.act, Student.init_carry),
            student_params=p,
        )
        pi, _ = policy.sequence(p, policy.initial_carry(4), jnp.asarray(d.obs), jnp.asarray(d.reset))
        return d, np.abs(np.asarray(pi.mode()) - d.action)[d.valid].mean(0)

    p, losses, _ = imitation.fit(
        policy, policy.init(jax.random.key(0), env.observation_size), demos, jax.random.key(1), 300, 4, 3e-3
    )
    losses = np.asarray(losses)
    assert np.isfinite(losses).all() and losses[-20:].mean() < 0.01 * losses[:5].mean()
    # Fitted on the teacher's states alone, it may err where its own track drifts from the
    # teacher's (by how much depends on the draw); after one DAgger round (its own states,
    # the teacher's labels) it acts as the teacher would on the states it reaches.
    sailed, before = on_its_own_states(p)
    p, _, _ = imitation.fit(policy, p, demos.concatenate(sailed), jax.random.key(2), 300, 8, 3e-3)
    _, after = on_its_own_states(p)
    assert after.max() < 0.02, (before, after)
    # It sails the teacher's tracks (to 0.5 m over the first 40 s, before any episode ends).
    (ep,) = evaluation.evaluate_params(Student, jax.tree.map(lambda x: x[None], p), env, params, 4, record=True)
    (ref,) = evaluation.evaluate_params(Seeker(), {"unused": jnp.zeros((1, 1))}, env, params, 4, record=True)
    assert ref["steps"].min() > 80
    assert np.abs(ep["track"][:80] - ref["track"][:80]).max() < 0.5


def test_with_held_out_episodes_the_fit_returns_the_parameters_that_erred_least_on_them(setting, demos):
    from usv_jax.agents.networks import build_actor_critic, policy_of
    from usv_jax.training import imitation

    env, _ = setting
    policy = policy_of(build_actor_critic("lstm", env.action_size, env.observation_size, (32,), 1, 32, 16, 4, -0.5))
    fitted, held_out = demos.episodes(slice(0, 3)), demos.episodes(slice(3, 4))
    p0 = policy.init(jax.random.key(0), env.observation_size)
    p, losses, curve = imitation.fit(
        policy, p0, fitted, jax.random.key(1), 200, 3, 3e-3, holdout=held_out, eval_every=25
    )
    assert [s for s, _ in curve] == list(range(0, 201, 25)) and losses.shape == (200,)
    assert curve[0][1] == pytest.approx(float(imitation.error(policy, p0, jax.tree.map(jnp.asarray, held_out))))
    best = min(e for _, e in curve)
    assert best < 0.5 * curve[0][1]
    assert float(imitation.error(policy, p, jax.tree.map(jnp.asarray, held_out))) == pytest.approx(best, rel=1e-5)
    with pytest.raises(
        ValueError, match=r"imitation.fit: eval_every=30 is invalid with holdout: a positive divisor of updates=200"
    ):
        imitation.fit(policy, p0, fitted, jax.random.key(1), 200, 3, 3e-3, holdout=held_out, eval_every=30)
    # The absolute error: per step the summed |action - label|, and a fit that lowers it.
    d = jax.tree.map(jnp.asarray, held_out)
    pi, _ = policy.sequence(p0, policy.initial_carry(1), d.obs, d.reset)
    w = np.asarray(d.valid, np.float64)
    by_hand = (np.abs(np.asarray(pi.mode() - d.action)).sum(-1) * w).sum() / w.sum()
    assert float(imitation.error(policy, p0, d, "l1")) == pytest.approx(by_hand, rel=1e-5)
    _, _, l1_curve = imitation.fit(
        policy, p0, fitted, jax.random.key(1), 100, 3, 3e-3, holdout=held_out, eval_every=50, loss="l1"
    )
    assert l1_curve[0][1] == pytest.approx(by_hand, rel=1e-5) and min(e for _, e in l1_curve) < 0.7 * by_hand
    with pytest.raises(ValueError, match=r"imitation.fit: loss='l3' is invalid: choose one of \('l2', 'l1'\)"):
        imitation.fit(policy, p0, fitted, jax.random.key(1), 100, loss="l3")
