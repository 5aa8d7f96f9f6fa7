"""Agents: the squashed-Gaussian log-probability, LSTM carry resets, GAE with truncation,
the truncation bootstrap in the rollout, seed vmapping, and learning on small tasks."""

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from usv_jax.agents import a2c, common, ppo, sac, shuffle
from usv_jax.agents.common import make_train, run_updates
from usv_jax.agents.distributions import SquashedGaussian
from usv_jax.agents.networks import MLP, ActorCritic, FrameStackActorCritic, LSTMActorCritic, TwinCritic, policy_of
from usv_jax.agents.rollout import PendingTimeouts, collect, gae, init_rollout, timeout_slots
from usv_jax.env.cue_memory import CueMemoryEnv
from usv_jax.evaluation import evaluate_params, summarise
from usv_jax.training.config import EnvConfig


@pytest.fixture(scope="module")
def open_water():
    return EnvConfig(scenario="open_water", n_rays=16, pool_size=32).make()


def test_squashed_gaussian_log_prob_matches_change_of_variables():
    mean = jnp.array([[0.3, -1.0], [2.0, 0.0]])
    log_std = jnp.array([-0.5, 0.2])
    pi = SquashedGaussian.create(mean, log_std)
    raw = jnp.array([[0.1, -2.0], [25.0, -30.0]])  # includes |u| where tanh(u) rounds to 1
    lp = np.asarray(pi.log_prob_raw(raw), np.float64)
    m, s, u = np.asarray(mean, np.float64), np.exp(np.asarray(log_std, np.float64)), np.asarray(raw, np.float64)
    gauss = -0.5 * ((u - m) / s) ** 2 - np.log(s) - 0.5 * np.log(2 * np.pi)
    # log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), exact in float64 for large |u|
    log_det = 2 * (np.log(2) - u - np.logaddexp(0, -2 * u))
    np.testing.assert_allclose(lp, (gauss - log_det).sum(-1), rtol=1e-5)
    assert np.all(np.isfinite(lp))
    a, lp2 = pi.sample_and_log_prob(jax.random.key(0))
    assert np.all(np.abs(np.asarray(a)) <= 1.0) and np.all(np.isfinite(np.asarray(lp2)))


def test_lstm_carry_resets_inside_the_scan():
    net = LSTMActorCritic(lstm_size=16, embed=8, hidden=(16,))
    params = policy_of(net).init(jax.random.key(0), 5)
    obs = jax.random.normal(jax.random.key(1), (10, 3, 5))
    reset = jnp.zeros((10, 3), bool).at[0].set(True).at[6, 1].set(True)
    _, _, v_full = net.apply(params, net.initialize_carry(3), obs, reset)
    # Boat 1 from step 6 on must equal a fresh sequence started at step 6.
    _, _, v_fresh = net.apply(params, net.initialize_carry(3), obs[6:], jnp.zeros((4, 3), bool).at[0].set(True))
    np.testing.assert_allclose(v_full[6:, 1], v_fresh[:, 1], rtol=1e-5, atol=1e-6)
    # Boat 0 was not reset at step 6: its memory of steps 0-5 changes the value.
    assert np.max(np.abs(np.asarray(v_full[6:, 0] - v_fresh[:, 0]))) > 1e-4


def test_whole_sequence_lstm_equals_the_scanned_flax_cell_in_outputs_and_gradients():
    """usv_jax.agents.lstm (one input matmul, a hand-written backward pass) against
    nn.scan of OptimizedLSTMCell: same parameters, outputs and gradients (parameters,
    initial carry and inputs) to float rounding, with resets inside the sequence."""
    T, B, D = 7, 5, 11
    k = jax.random.split(jax.random.key(0), 4)
    obs = jax.random.normal(k[0], (T, B, D))
    reset = jax.random.uniform(k[1], (T, B)) < 0.25
    carry = (jax.random.normal(k[2], (B, 8)), jax.random.normal(k[3], (B, 8)))
    scanned, fused = (LSTMActorCritic(2, (16, 16), 2, 8, 6, fused=f) for f in (False, True))
    params = scanned.init(jax.random.key(1), carry, obs, reset)
    assert jax.tree.structure(params) == jax.tree.structure(fused.init(jax.random.key(1), carry, obs, reset))

    def loss(net):
        def f(p, c, o):
            c, pi, v = net.apply(p, c, o, reset)
            return jnp.sum(pi.mean**2) + jnp.sum(v**3) + jnp.sum(c[0] * c[1])

        return jax.value_and_grad(f, argnums=(0, 1, 2))

    (va, ga), (vf, gf) = loss(scanned)(params, carry, obs), loss(fused)(params, carry, obs)
    np.testing.assert_allclose(vf, va, rtol=1e-6)
    for x, y in zip(jax.tree.leaves(ga), jax.tree.leaves(gf)):
        np.testing.assert_allclose(y, x, rtol=1e-5, atol=1e-6 * float(jnp.max(jnp.abs(x))))


def test_frame_stack_sees_the_last_frames_and_zeros_after_a_reset():
    net = FrameStackActorCritic(hidden=(16,), frames=3, obs_size=2)
    params = policy_of(net).init(jax.random.key(0), 2)
    obs = jnp.arange(1.0, 13.0).reshape(6, 1, 2)  # frames (1,2), (3,4), ...
    reset = jnp.zeros((6, 1), bool).at[0].set(True).at[4].set(True)
    carry, _, values = net.apply(params, net.initialize_carry(1), obs, reset)
    # The carry after the sequence: the two frames before the last, with step 4's reset
    # having cleared what came before it.
    np.testing.assert_array_equal(np.asarray(carry), [[9.0, 10.0, 11.0, 12.0]])
    expected_input = np.array(
        [
            [0, 0, 0, 0, 1, 2],
            [0, 0, 1, 2, 3, 4],
            [1, 2, 3, 4, 5, 6],
            [3, 4, 5, 6, 7, 8],
            [0, 0, 0, 0, 9, 10],
            [0, 0, 9, 10, 11, 12],
        ],
        np.float32,
    )
    # Same heads on the explicit stacked inputs (as a plain MLP actor-critic with 6 inputs).
    from usv_jax.agents.networks import PolicyValueHeads

    direct = PolicyValueHeads(2, (16,), 1).apply(
        {"params": params["params"]["PolicyValueHeads_0"]}, jnp.asarray(expected_input)
    )[1]
    np.testing.assert_allclose(values[:, 0], direct, rtol=1e-6)


def test_gae_matches_reference_loop():
    rng = np.random.default_rng(0)
    T, B = 7, 3
    v, r = rng.normal(size=(T, B)), rng.normal(size=(T, B))
    d = rng.uniform(size=(T, B)) < 0.3
    last = rng.normal(size=B)
    gamma, lam = 0.97, 0.9
    adv_ref = np.zeros((T, B))
    nxt_adv, nxt_v = np.zeros(B), last
    for t in reversed(range(T)):
        keep = 1 - d[t]
        delta = r[t] + gamma * nxt_v * keep - v[t]
        nxt_adv = delta + gamma * lam * keep * nxt_adv
        adv_ref[t], nxt_v = nxt_adv, v[t]
    adv, target = gae(jnp.asarray(v), jnp.asarray(last), jnp.asarray(r), jnp.asarray(d), gamma, lam)
    np.testing.assert_allclose(adv, adv_ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(target, adv_ref + v, rtol=1e-5, atol=1e-6)


def test_the_minibatch_shuffle_is_jax_random_permutation_bit_for_bit():
    # Sizes around the digit widths (n = 2**k needs k position bits) and PPO's batches;
    # every key of a round sorted stably, ties (forced by few distinct keys) in index order.
    for n in (0, 1, 2, 3, 100, 8192, 32767, 32768, 32769, 70000):
        for seed in (0, 1):
            key = jax.random.key(seed)
            got = jax.jit(lambda k, n=n: shuffle.permutation(k, n))(key)
            want = jax.random.permutation(key, n)
            assert got.dtype == want.dtype
            np.testing.assert_array_equal(got, want, err_msg=f"n={n}, seed={seed}")
    rng = np.random.default_rng(0)
    for keys in (rng.integers(0, 5, 32768), rng.integers(0, 2**32, 5000, dtype=np.uint64)):
        keys = keys.astype(np.uint32)
        got = jax.jit(shuffle.stable_argsort_u32)(jnp.asarray(keys))
        np.testing.assert_array_equal(got, np.argsort(keys, kind="stable"))
    with pytest.raises(ValueError, match="permutation n=-1 is invalid"):
        shuffle.permutation(jax.random.key(0), -1)


def test_truncated_steps_bootstrap_from_the_value_of_final_obs(open_water):
    """Rewards are switched off, so a step's learning reward is gamma V(final_obs) at a
    time-out and exactly 0 elsewhere; V(final_obs) is recomputed by replaying the env."""
    env, params = open_water
    from usv_jax.env.reward import RewardParams

    zero = RewardParams(**{k: 0.0 for k in ("end", "distance", "proximity", "collision", "direction", "drift", "time")})
    params = params.replace(max_steps=3, reward=zero)
    net = ActorCritic(env.action_size, (16,))
    policy = policy_of(net)
    net_params = policy.init(jax.random.key(0), env.observation_size)
    rs0 = init_rollout(env, params, policy, jax.random.key(1), 4)
    gamma = 0.9
    # 7 steps with a time limit of 3: every boat times out twice (steps 2 and 5), so the
    # buffer of held time-outs needs ceil(7 / 3) = 3 slots per boat.
    assert timeout_slots(env, params, 7) == 3 and timeout_slots(env, params, 3) == 1
    _, batch, _, _, _ = collect(env, params, policy, net_params, rs0, 7, 1.0, gamma)
    state, key = rs0.env_state, rs0.key
    # Op by op, replaying the env costs more than compiling it.
    step = jax.jit(env.step_batch)
    value = jax.jit(lambda obs: net.apply(net_params, obs)[1][:, 0])
    for t in range(7):
        key, _, k_env = jax.random.split(key, 3)
        _, state, _, term, trunc, info = step(k_env, state, jnp.tanh(batch.raw_action[t]), params)
        v_final = value(info["final_obs"])
        expected = np.where(np.asarray(trunc), gamma * np.asarray(v_final), 0.0)
        np.testing.assert_allclose(batch.reward[t], expected, rtol=1e-5, atol=1e-7)
        if t in (2, 5):
            assert np.all(np.asarray(trunc)) and np.all(np.abs(np.asarray(v_final)) > 0)
        np.testing.assert_array_equal(batch.done[t], np.asarray(info["done"]))
    # rejax's rule, for comparisons with it: a time-out is a termination, nothing bootstrapped.
    _, plain, _, _, _ = collect(env, params, policy, net_params, rs0, 7, 1.0, gamma, bootstrap_timeouts=False)
    assert np.all(np.asarray(plain.reward) == 0.0) and np.any(np.asarray(batch.reward) != 0.0)


def test_correlated_exploration_noise_keeps_the_policy_marginal_and_restarts_each_episode(open_water):
    """``noise_correlation`` rho: the noise behind each pre-tanh action, (raw - mean) / std,
    is N(0, 1) at every step (so the stored log-probability is the policy's own), its lag-1
    correlation within an episode is rho, and an episode's first step draws it afresh."""
    env, params = open_water
    params = params.replace(max_steps=6)  # every boat starts a new episode at least every 6 steps
    policy = policy_of(ActorCritic(env.action_size, (16,)))
    net_params = policy.init(jax.random.key(0), env.observation_size)
    rho, boats, steps = 0.9, 256, 36
    rs0 = init_rollout(env, params, policy, jax.random.key(1), boats, noise_correlation=rho)
    _, batch, *_ = jax.jit(lambda p, rs: collect(env, params, policy, p, rs, steps, 1.0, 0.99, noise_correlation=rho))(
        net_params, rs0
    )
    flat = lambda x: x.reshape(steps * boats, *x.shape[2:])  # noqa: E731
    _, pi, _ = policy.step(net_params, None, flat(batch.obs), flat(batch.reset))
    eps = np.asarray((flat(batch.raw_action) - pi.mean) / jnp.exp(pi.log_std)).reshape(steps, boats, -1)
    np.testing.assert_allclose(flat(batch.log_prob), pi.log_prob_raw(flat(batch.raw_action)), rtol=1e-5, atol=1e-5)
    assert abs(eps.mean()) < 0.03 and abs(eps.std() - 1.0) < 0.03
    reset = np.asarray(batch.reset)[1:]
    assert 0.1 < reset.mean() < 0.5  # both kinds of step are well represented
    within = [np.corrcoef(eps[1:, :, a][~reset], eps[:-1, :, a][~reset])[0, 1] for a in range(2)]
    across = [np.corrcoef(eps[1:, :, a][reset], eps[:-1, :, a][reset])[0, 1] for a in range(2)]
    np.testing.assert_allclose(within, rho, atol=0.02)
    np.testing.assert_allclose(across, 0.0, atol=0.06)
    with pytest.raises(ValueError, match=r"PPOConfig.noise_correlation=1.0 is invalid: must lie in \[0.0, 1.0\)"):
        ppo.PPOConfig(noise_correlation=1.0)


def test_held_time_outs_give_each_boat_the_value_of_its_own_time_out_steps():
    """Up to 3 time-outs per boat in 9 steps, at random steps: the values after the
    rollout are those of each time-out's own observation and carry, 0 at every other step."""
    T, B, S = 9, 32, 3
    k_t, k_obs, k_c, k_w = jax.random.split(jax.random.key(0), 4)
    # At most one time-out in each third of the rollout, as a time limit of 3 steps allows.
    third = jax.random.randint(k_t, (3, B), 0, 4)  # 3: none in that third
    truncated = jnp.stack([third[t // 3] == t % 3 for t in range(T)])  # [T, B]
    obs = jax.random.normal(k_obs, (T, B, 6))
    carry = (jax.random.normal(k_c, (T, B, 3)), None)
    w = jax.random.normal(k_w, (6,))

    def value_of(carry, obs):  # depends on each row's carry and observation
        return jnp.tanh(obs @ w) + carry[0].sum(-1)

    def run(truncated):
        pending = PendingTimeouts.empty(S, obs[0], jax.tree.map(lambda c: c[0], carry))

        def step(pending, x):
            return pending.hold(*x)

        pending, slot = jax.lax.scan(step, pending, (truncated, obs, carry))
        return pending.values(value_of, slot)

    got = jax.jit(run)(truncated)
    want = jnp.where(truncated, value_of(carry, obs), 0.0)
    assert int(jnp.max(jnp.sum(truncated, 0))) == S and 0 < int(jnp.sum(truncated)) < T * B
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)


TINY = dict(num_boats=16, rollout_len=8, epochs=2, minibatches=2, hidden=(16,), total_steps=16 * 8 * 3)


def test_vmapped_seeds_equal_lone_runs(open_water):
    env, params = open_water
    algo = ppo.make_algorithm(ppo.PPOConfig(network="mlp", **TINY), env, params)
    keys = jax.random.split(jax.random.key(0), 2)
    batched, _ = jax.jit(jax.vmap(make_train(algo)))(keys)
    lone, _ = jax.jit(make_train(algo))(keys[1])
    for a, b in zip(jax.tree.leaves(batched.params), jax.tree.leaves(lone.params)):
        np.testing.assert_allclose(a[1], b, rtol=2e-5, atol=2e-6)


def test_the_raveled_optimiser_steps_as_the_per_leaf_one_does():
    """Adam and the global-norm clip on all parameters raveled into one vector give the
    per-leaf optimiser's updates, step after step, with the clip active and inactive, on a
    pytree of mixed shapes (PPO learning the same with either: the slow test below)."""
    k_p, k_g = jax.random.split(jax.random.key(0))
    params = {"w": jax.random.normal(k_p, (5, 3)), "b": jnp.zeros(3), "head": {"k": jnp.ones((3, 1))}}
    grads = [jax.tree.map(lambda x, k=k: jax.random.normal(k, x.shape), params) for k in jax.random.split(k_g, 4)]
    for max_grad_norm in (1e-3, 1e3):
        moved = []
        for tx in (common.adam(1e-2, max_grad_norm), common.adam(1e-2, max_grad_norm, raveled=False)):
            p, opt = params, tx.init(params)
            for g in grads:
                upd, opt = tx.update(g, opt, p)
                p = jax.tree.map(lambda a, u: a + u, p, upd)
            moved.append(jax.tree.map(lambda a, b: a - b, p, params))
        assert max(float(jnp.max(jnp.abs(x))) for x in jax.tree.leaves(moved[0])) > 1e-5
        for a, b in zip(jax.tree.leaves(moved[0]), jax.tree.leaves(moved[1]), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-9)


# Slow (50-75 s a case on 2 cores): the steps above are the unit, this is PPO end to end.
@pytest.mark.slow
@pytest.mark.parametrize("network", ["mlp", "lstm"])
def test_the_raveled_optimiser_learns_what_the_per_leaf_one_does(open_water, network, monkeypatch):
    """Adam and the global-norm clip on all parameters raveled into one vector (the
    default, for speed) give the parameters of the per-leaf optimiser after two updates,
    with the clip active (a tiny max_grad_norm) and inactive, RND on for the LSTM."""
    env, params = open_water
    base = ppo.PPOConfig(network=network, use_rnd=network == "lstm", **TINY)
    norms = jnp.array([1e-3, 1e3])

    def trained(max_grad_norm):
        algo = ppo.make_algorithm(base.replace(max_grad_norm=max_grad_norm), env, params)
        state = algo.init(jax.random.key(4))
        return state.params, run_updates(algo, state, 2)[0].params

    runs = []
    for tx in (common.adam, lambda *a: common.adam(*a, raveled=False)):
        monkeypatch.setattr(ppo, "adam", tx)
        runs.append(jax.jit(jax.vmap(trained))(norms))
    (start, raveled), (_, per_leaf) = runs
    moved = [float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree.leaves(raveled), jax.tree.leaves(start))]
    assert max(moved) > 1e-4
    for a, b, s in zip(jax.tree.leaves(raveled), jax.tree.leaves(per_leaf), jax.tree.leaves(start)):
        np.testing.assert_allclose(a - s, b - s, rtol=2e-3, atol=1e-7)  # the learned change itself


class _ConcatTwinCritic(nn.Module):
    """The twin critic as it was: one MLP on the concatenated (obs, action)."""

    hidden: tuple = (16, 16)
    layer_norm: bool = True

    @nn.compact
    def __call__(self, obs, action):
        ensemble = nn.vmap(
            MLP, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None, out_axes=0, axis_size=2
        )
        return ensemble(self.hidden, 1, 1.0, "relu", self.layer_norm)(jnp.concatenate([obs, action], -1))[..., 0]


def test_the_twin_critic_with_split_inputs_computes_what_the_concatenated_one_does():
    """The critic's first layer as one product per input (:class:`ConcatDense`, so the
    actor's dQ/d(action) does not form the observation columns) has the parameters of the
    concatenated layer, its Q values and gradients (SAC learning the same with either:
    the slow test below)."""
    k_o, k_a, k_p = jax.random.split(jax.random.key(0), 3)
    obs, action = jax.random.normal(k_o, (8, 5)), jax.random.normal(k_a, (8, 2))
    split, concat = TwinCritic((16, 16), layer_norm=True), _ConcatTwinCritic()
    params = split.init(k_p, obs, action)
    assert jax.tree.all(jax.tree.map(jnp.array_equal, params, concat.init(k_p, obs, action)))
    np.testing.assert_allclose(split.apply(params, obs, action), concat.apply(params, obs, action), rtol=1e-5)
    for argnums in (0, 2):  # the parameters (critic loss) and the action (actor loss)
        g_split, g_concat = (
            jax.grad(lambda p, o, a, net=net: jnp.sum(net.apply(p, o, a) ** 2), argnums)(params, obs, action)
            for net in (split, concat)
        )
        for a, b in zip(jax.tree.leaves(g_split), jax.tree.leaves(g_concat), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6)


@pytest.mark.slow  # 50 s on 2 cores; the values and gradients above are the unit
def test_the_twin_critic_with_split_inputs_learns_what_the_concatenated_one_does(open_water, monkeypatch):
    """SAC learns the same parameters with the split-input critic as with the
    concatenated one over 5 gradient steps."""
    env, env_params = open_water
    cfg = sac.SACConfig(num_boats=16, batch_size=64, learning_starts=64, total_steps=16 * 40, hidden=(16, 16))

    def trained():
        algo = sac.make_algorithm(cfg, env, env_params)
        state = algo.init(jax.random.key(3))
        return state.critic_params, run_updates(algo, state, 8)[0]

    start, new = jax.jit(trained)()
    monkeypatch.setattr(sac, "TwinCritic", lambda hidden, layer_norm: _ConcatTwinCritic(hidden, layer_norm))
    _, old = jax.jit(trained)()
    assert int(new.grad_steps) == 5
    moved = max(
        float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree.leaves(new.critic_params), jax.tree.leaves(start))
    )
    assert moved > 1e-4
    for a, b in zip(
        jax.tree.leaves((new.critic_params, new.actor_params)), jax.tree.leaves((old.critic_params, old.actor_params))
    ):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6)


@pytest.mark.slow  # a feature of the config pytree; vmapped seeds are in the default run
def test_learning_rate_can_be_vmapped(open_water):
    env, params = open_water
    base = ppo.PPOConfig(network="mlp", **TINY)

    def train_with(key, lr):
        return make_train(ppo.make_algorithm(base.replace(lr=lr), env, params))(key)[0].params

    lrs = jnp.array([1e-4, 1e-2])
    out = jax.jit(jax.vmap(train_with, in_axes=(None, 0)))(jax.random.key(3), lrs)
    lone = jax.jit(lambda k: train_with(k, 1e-2))(jax.random.key(3))
    for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(lone)):
        np.testing.assert_allclose(a[1], b, rtol=2e-5, atol=2e-6)
    leaf = jax.tree.leaves(out)[-1]
    assert not np.allclose(leaf[0], leaf[1])


def _late_mean(metrics, key, frac=0.2):
    v = np.asarray(metrics[key])
    return float(np.nanmean(v[-max(1, int(len(v) * frac)) :]))


def _early_mean(metrics, key, frac=0.2):
    v = np.asarray(metrics[key])
    return float(np.nanmean(v[: max(1, int(len(v) * frac))]))


# The LSTM policy (the main job's) stays in the default run; the MLP one is slow.
@pytest.mark.parametrize("network", [pytest.param("mlp", marks=pytest.mark.slow), "lstm"])
def test_ppo_reaches_the_goal_in_open_water(open_water, network):
    """Deterministic success on the 50 held-out open-water scenarios after a fixed budget
    (about 120k / 250k env steps), for the median of 3 vmapped seeds: one seed's outcome
    depends on the CPU's rounding (key(0) alone, the test's seed until 2026-12-21, reached
    0.76 with the LSTM on a 2-core AMD EPYC, where these three reach 1.0)."""
    env, params = open_water
    steps = {"mlp": 64 * 32 * 60, "lstm": 64 * 32 * 120}[network]
    cfg = ppo.PPOConfig(
        network=network,
        num_boats=64,
        rollout_len=32,
        hidden=(64, 64),
        lstm_size=64,
        embed=64,
        total_steps=steps,
        epochs=4,
        lr=3e-4,
    )
    algo = ppo.make_algorithm(cfg, env, params)
    states, _ = jax.jit(jax.vmap(make_train(algo)))(jax.random.split(jax.random.key(0), 3))
    eval_env, eval_params = EnvConfig(scenario="open_water", n_rays=16).make_eval("open_water")
    per_seed = evaluate_params(algo, algo.params_of(states), eval_env, eval_params, 50)
    success = sorted(summarise(e)["success_rate"] for e in per_seed)
    assert success[1] >= 0.9, success


def _greedy_cue_success(algo, policy_params, env, n=512):
    """Deterministic success over ``n`` fresh cue-memory episodes (one per boat)."""
    obs, state = env.reset_batch(jax.random.key(9), n)
    carry, reset, success = algo.init_carry(n), jnp.ones((n,), bool), jnp.zeros((n,))
    act, step = jax.jit(algo.act), jax.jit(env.step_batch)  # op by op, every primitive compiles
    for t in range(env.delay + 1):
        carry, action = act(policy_params, carry, obs, reset)
        obs, state, _, _, _, info = step(jax.random.key(t), state, action)
        reset, success = info["done"], success + info["success"]
    return float(success.mean())


@pytest.mark.parametrize("network", ["lstm", "mlp", "stack"])
def test_only_the_lstm_remembers_a_cue_across_eight_blank_steps(network):
    """The cue is shown at t = 0 and asked for at t = 8: the LSTM answers it after 80 updates
    (82k env steps); the MLP and a 4-frame stack see the same query whatever the cue and stay
    at chance (50%) with the same budget."""
    env = CueMemoryEnv(delay=8)
    cfg = ppo.PPOConfig(
        network=network,
        num_boats=64,
        rollout_len=16,
        hidden=(32, 32),
        lstm_size=32,
        embed=32,
        frame_stack=4,
        total_steps=64 * 16 * 80,
        reward_scale=1.0,
        lr=1e-3,
        epochs=4,
    )
    algo = ppo.make_algorithm(cfg, env, None)
    state, _ = jax.jit(make_train(algo))(jax.random.key(0))
    success = _greedy_cue_success(algo, algo.params_of(state), env)
    if network == "lstm":
        assert success >= 0.95
    else:
        assert 0.35 <= success <= 0.65


def test_a2c_improves_the_return(open_water):
    env, params = open_water
    cfg = a2c.A2CConfig(num_boats=64, hidden=(64, 64), total_steps=64 * 8 * 300)
    _, m = jax.jit(make_train(a2c.make_algorithm(cfg, env, params)))(jax.random.key(0))
    assert _late_mean(m, "episode_return") > _early_mean(m, "episode_return") + 50.0


@pytest.mark.slow  # SAC learning stays in the default run on the pendulum (test_standard_tasks)
def test_sac_reaches_the_goal_in_open_water(open_water):
    """The ``sac`` preset's recipe (one batched step, one gradient step of 256 per
    iteration, n-step LayerNorm critics) with 32 boats and 64 x 64 networks: deterministic
    success on the 50 held-out open-water scenarios after 48k env steps, 1,437 gradient
    steps (when written, 16k steps gave 0% and 32k 100%)."""
    env, params = open_water
    cfg = sac.SACConfig(
        num_boats=32, batch_size=256, learning_starts=2048, total_steps=48_000, hidden=(64, 64), buffer_size=50_000
    )
    algo = sac.make_algorithm(cfg, env, params)
    state, m = jax.jit(make_train(algo))(jax.random.key(0))
    assert int(state.grad_steps) == 1437 and float(m["replay_ratio"][-1]) == 8.0
    eval_env, eval_params = EnvConfig(scenario="open_water", n_rays=16).make_eval("open_water")
    (episodes,) = evaluate_params(
        algo, jax.tree.map(lambda x: x[None], algo.params_of(state)), eval_env, eval_params, 50
    )
    assert summarise(episodes)["success_rate"] >= 0.9


def test_sac_n_step_sample_stops_at_episode_ends_and_bootstraps_from_the_final_obs():
    """3-step returns from a one-boat buffer with a termination (row 4) and a time-out
    (row 7), against the definition: rewards summed up to the window's end or the
    episode's, discount gamma^k (0 after a termination), bootstrap from the next
    observation of the last row used (the time-out's final observation)."""
    rows, n, gamma = 10, 3, 0.9
    buf = sac.ReplayBuffer.create(16, 1, 1, 2)
    terminated, done = {4}, {4, 7}
    for t in range(rows):
        buf = buf.add(
            jnp.full((1, 1), float(t)),
            jnp.zeros((1, 2)),
            jnp.full((1,), t + 1.0),
            jnp.full((1, 1), t + 0.5),
            jnp.array([t in terminated]),
            jnp.array([t in done]),
        )
    obs, _, ret, boot, discount = buf.sample(jax.random.key(0), 512, n, gamma)
    starts = np.asarray(obs[:, 0]).astype(int)
    assert set(starts) == set(range(rows - n + 1))  # every start whose window was written
    for s0, r, b, d in zip(starts, np.asarray(ret), np.asarray(boot[:, 0]), np.asarray(discount)):
        want_r, k, last, ended = 0.0, 0, s0, False
        for j in range(n):
            t = s0 + j
            want_r += gamma**j * (t + 1.0)
            k, last = j + 1, t
            if t in done:
                ended = t in terminated
                break
        np.testing.assert_allclose(r, want_r, rtol=1e-6)
        assert b == last + 0.5
        np.testing.assert_allclose(d, 0.0 if ended else gamma**k, rtol=1e-6)


@pytest.mark.parametrize("network", ["mlp", "lstm", "stack"])
def test_every_actor_critic_starts_with_the_configured_exploration_noise(network):
    """``PPOConfig.log_std_init``: the untrained policy's pre-tanh std is exp(log_std_init)
    on every action dimension, whatever the network (default -0.5)."""
    for log_std in (-0.5, -2.0):
        cfg = ppo.PPOConfig(network=network, hidden=(8,), lstm_size=8, embed=0, log_std_init=log_std)
        policy = policy_of(ppo.actor_critic(cfg, 2, 6))
        params = policy.init(jax.random.key(0), 6)
        _, pi, _ = policy.step(params, policy.initial_carry(3), jnp.ones((3, 6)), jnp.ones((3,), bool))
        assert pi.log_std.shape == (3, 2)
        np.testing.assert_allclose(np.asarray(pi.log_std), log_std)


def test_bad_agent_config_names_the_field():
    with pytest.raises(ValueError, match="PPOConfig.lr"):
        ppo.PPOConfig(lr=-1.0)
    with pytest.raises(ValueError, match="PPOConfig.minibatches"):
        ppo.PPOConfig(network="lstm", num_boats=10, minibatches=4)
    with pytest.raises(ValueError, match="PPOConfig.network"):
        ppo.PPOConfig(network="gru")
    with pytest.raises(ValueError, match=r"PPOConfig.log_std_init=-9.0 is invalid: must lie in \[-5.0, 2.0\]"):
        ppo.PPOConfig(log_std_init=-9.0)
    with pytest.raises(
        ValueError,
        match=r"PPOConfig.teacher='expert' is invalid: choose one of "
        r"\('none', 'colreg_pilot', 'colreg_pilot_rule17', 'colreg_pilot_rule17_late', "
        r"'colreg_pilot_rule17_late_damped', 'colreg_pilot_rule17_late_clear', "
        r"'colreg_pilot_rule17_late_slow', 'colreg_pilot_rule17_late_band', 'colreg_plans', 'init_policy'\)",
    ):
        ppo.PPOConfig(teacher="expert")
    with pytest.raises(ValueError, match="PPOConfig.teacher_anneal"):
        ppo.PPOConfig(teacher_anneal=0.0)
    for teacher, plans in (("colreg_plans", ""), ("colreg_pilot", "plans.json")):
        with pytest.raises(ValueError, match=rf"PPOConfig.teacher_plans='{plans}' is invalid with teacher='{teacher}'"):
            ppo.PPOConfig(teacher=teacher, teacher_plans=plans)
    with pytest.raises(ValueError, match="SACConfig.tau"):
        sac.SACConfig(tau=1.5)
    with pytest.raises(ValueError, match="SACConfig.buffer_size"):
        sac.SACConfig(num_boats=128, buffer_size=64)


def test_the_plan_teacher_labels_each_boat_with_the_plan_of_its_scenario_at_its_time(tmp_path):
    """agent.teacher=colreg_plans: in the rollout, each boat's teacher action is the plan of
    the pool scenario it sails (EnvState.scenario_index) at the episode's time."""
    import json

    from usv_jax.agents.plan_teacher import PLAN_FIELDS, PlanTeacher, plan_action, pool_identity

    env, params = EnvConfig(scenario="colreg_headon", n_rays=8, pool_size=2, ray_velocity=True).make()
    # Scenario 0: a 0.6 starboard rudder from the start on; scenario 1: 0.3 from 1 s to 3 s.
    plans = [(0.0, 0.6, 1e6, 0.0), (1.0, 0.3, 2.0, 0.0)]
    path = tmp_path / "plans.json"
    path.write_text(json.dumps({**pool_identity(env), "teacher_plans": [dict(zip(PLAN_FIELDS, p)) for p in plans]}))
    teacher = PlanTeacher.from_file(str(path), env, params)
    cfg = ppo.PPOConfig(num_boats=16, rollout_len=10, minibatches=1, hidden=(8,))
    policy = policy_of(ppo.actor_critic(cfg, env.action_size, env.observation_size))
    policy_params = policy.init(jax.random.key(1), env.observation_size)
    rs = init_rollout(env, params, policy, jax.random.key(0), 16, teacher)
    _, batch, *_ = collect(env, params, policy, policy_params, rs, 10, 1.0, 0.99, teacher=teacher)
    scenario = np.asarray(rs.env_state.scenario_index)
    assert set(scenario) == {0, 1}
    # Episodes start at the rollout's start and last past its 10 steps (5 s): t = i dt.
    assert not np.asarray(batch.done).any()
    got = np.asarray(batch.teacher_action)
    throttle = env.start_rps / float(params.vessel.n_max)
    np.testing.assert_allclose(got[..., 0], throttle, rtol=1e-6)
    np.testing.assert_allclose(got[:, scenario == 0, 1], 0.6)
    turning = (np.arange(10) * params.dt >= 1.0) & (np.arange(10) * params.dt < 3.0)
    np.testing.assert_allclose(got[turning][:, scenario == 1, 1], 0.3)
    seek = jax.vmap(lambda o: plan_action(jnp.full((16, 4), 1e9), jnp.zeros(16), o, throttle))(batch.obs)
    np.testing.assert_allclose(got[~turning][:, scenario == 1], np.asarray(seek)[~turning][:, scenario == 1], atol=1e-6)
    # A plan file searched on another pool, or none, is refused by name.
    other, other_params = EnvConfig(scenario="colreg_headon", n_rays=8, pool_size=3, ray_velocity=True).make()
    with pytest.raises(
        ValueError, match=r"teacher_plans='.*plans.json' was searched on pool 'colreg_headon' with 2 seeds"
    ):
        PlanTeacher.from_file(str(path), other, other_params)
    with pytest.raises(ValueError, match=r"teacher_plans='.*missing.json' cannot be read"):
        PlanTeacher.from_file(str(tmp_path / "missing.json"), env, params)


def test_a_kickstarted_ppo_imitates_the_colreg_pilot_while_the_weight_lasts():
    """agent.teacher=colreg_pilot: the rollout labels every observation with the pilot's
    action and the loss adds the squared distance of the policy's mode action to it, with a
    weight falling linearly from teacher_coef to 0 over teacher_anneal of the run."""
    env, params = EnvConfig(
        scenario="colreg_headon", n_rays=8, pool_size=8, ray_velocity=True, target_obs="ais_encounter"
    ).make()
    cfg = ppo.PPOConfig(
        num_boats=32,
        rollout_len=16,
        minibatches=4,
        hidden=(32, 32),
        teacher="colreg_pilot",
        teacher_coef=5.0,
        total_steps=32 * 16 * 40,
        lr=1e-3,
    )
    _, m = jax.jit(make_train(ppo.make_algorithm(cfg, env, params)))(jax.random.key(0))
    weight, loss = np.asarray(m["teacher_weight"]), np.asarray(m["teacher_loss"])
    np.testing.assert_allclose(weight[[0, 10, 20, 39]], [5.0, 2.5, 0.0, 0.0], atol=1e-5)
    # Here it falls from 0.8 to 0.1 by updates 14-19 (with teacher_coef=0 it rises to 1.6).
    assert loss[14:20].mean() < 0.3 * loss[:3].mean(), loss
    with pytest.raises(
        ValueError,
        match=r"PPOConfig.teacher='colreg_pilot'\) needs env obs_mode='ego' and "
        r"target_obs of \('ais_encounter', 'ais_encounter_heading', 'ais_encounter_heading_cpa', "
        r"'ais_encounter_heading_cpa_extremis'\)",
    ):
        ppo.make_algorithm(cfg, *EnvConfig(scenario="colreg_headon", n_rays=8, pool_size=8).make())


def test_the_imitation_loss_is_the_mean_or_the_weighted_mean_and_the_stand_on_weight_names_its_field():
    """ppo.imitation_loss: the plain mean; with weights (the stand-on weight on the steps
    where own ship stands on, 0 on steps without a label) the weighted mean.
    agent.teacher_stand_on_weight without a teacher, or without encounter types in the
    observation, is refused by name (colreg_pilot.standing_on, the mask, is tested in
    test_colreg; the near-target test below trains with the weight on)."""
    err = jnp.array([[1.0, 2.0], [3.0, 4.0]])
    assert float(ppo.imitation_loss(err)) == pytest.approx(2.5)
    weight = jnp.array([[1.0, 10.0], [0.0, 1.0]])  # a stand-on step at 10, an unlabelled one
    assert float(ppo.imitation_loss(err, weight)) == pytest.approx((1 + 20 + 4) / 12)
    assert float(ppo.imitation_loss(err, jnp.zeros_like(err))) == 0.0  # nothing labelled: no loss
    small = dict(num_boats=8, rollout_len=16, minibatches=2, hidden=(16,), total_steps=8 * 16 * 3)
    with pytest.raises(ValueError, match=r"teacher_stand_on_weight=10.0 needs env obs_mode='ego' and a target list"):
        ppo.make_algorithm(
            ppo.PPOConfig(**small, teacher="colreg_plans", teacher_plans="x.json", teacher_stand_on_weight=10.0),
            *EnvConfig(scenario="colreg_crossing", n_rays=8, pool_size=8, target_obs="ais").make(),
        )
    with pytest.raises(ValueError, match=r"teacher_stand_on_weight=10.0 is invalid with teacher='none'"):
        ppo.PPOConfig(**small, teacher_stand_on_weight=10.0)
    with pytest.raises(ValueError, match=r"teacher_stand_on_weight=0.0 is invalid"):
        ppo.PPOConfig(**small, teacher="colreg_pilot", teacher_stand_on_weight=0.0)


def test_near_targets_the_kickstarting_loss_reads_the_planners_labels_and_skips_the_unlabelled():
    """agent.teacher_planner_boats=K: the planning pilot relabels, each step, the K boats
    nearest a target within teacher_planner_range (usv_jax.agents.near_target_teacher), and
    the loss averages over labelled steps only: the NaN of "no label" reaches neither the
    loss nor the parameters (here with the stand-on weight on as well: both weigh the
    loss).  Bad settings name the field."""
    env, params = EnvConfig(
        scenario="colreg_headon", n_rays=8, pool_size=8, ray_velocity=True, target_obs="ais_encounter_heading"
    ).make()
    small = dict(
        num_boats=8, rollout_len=16, minibatches=2, hidden=(16,), teacher="colreg_pilot", total_steps=8 * 16 * 3
    )
    cfg = ppo.PPOConfig(
        **small,
        teacher_planner_boats=2,
        teacher_planner_range=200.0,
        teacher_planner_pick="random",
        teacher_stand_on_weight=4.0,
    )
    state, m = jax.jit(make_train(ppo.make_algorithm(cfg, env, params)))(jax.random.key(0))
    assert np.isfinite(np.asarray(m["teacher_loss"])).all() and np.asarray(m["teacher_loss"]).min() > 0
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(state.params))
    with pytest.raises(ValueError, match=r"teacher_planner_boats=2: ColregPlanner needs env .* target_obs='ais_enc"):
        ppo.make_algorithm(
            cfg, *EnvConfig(scenario="colreg_headon", n_rays=8, pool_size=8, target_obs="ais_encounter").make()
        )
    with pytest.raises(ValueError, match=r"teacher_planner_boats=2 is invalid with teacher='none'"):
        ppo.PPOConfig(**{**small, "teacher": "none"}, teacher_planner_boats=2)
    with pytest.raises(ValueError, match=r"teacher_planner_boats=9 is invalid"):
        ppo.PPOConfig(**small, teacher_planner_boats=9)
    with pytest.raises(
        ValueError, match=r"teacher_planner_pick='far' is invalid: choose one of \('nearest', 'random'\)"
    ):
        ppo.PPOConfig(**small, teacher_planner_boats=2, teacher_planner_pick="far")
    with pytest.raises(ValueError, match=r"teacher_planner_range=0.0 is invalid"):
        ppo.PPOConfig(**small, teacher_planner_boats=2, teacher_planner_range=0.0)


def test_a_run_starts_from_a_saved_policy_and_its_teacher_is_that_policy_frozen(open_water, tmp_path):
    """agent.init_policy=FILE: every seed starts from the file's parameters (the exploration
    noise from log_std_init); agent.teacher=init_policy labels each rollout step with that
    starting policy's deterministic action through its own LSTM carry; a file of another
    network is refused, naming the field."""
    from usv_jax.agents import start_policy

    env, env_params = open_water
    small = dict(network="lstm", lstm_size=16, embed=8, hidden=(16,), num_boats=16, rollout_len=8, minibatches=4)
    cfg = ppo.PPOConfig(**small, total_steps=16 * 8 * 3)
    policy = policy_of(ppo.actor_critic(cfg, env.action_size, env.observation_size))
    saved = jax.tree.map(lambda x: x + 0.1, policy.init(jax.random.key(7), env.observation_size))
    path = str(tmp_path / "start.msgpack")
    start_policy.save(path, saved)
    cfg = ppo.PPOConfig(**small, total_steps=16 * 8 * 3, init_policy=path, teacher="init_policy", log_std_init=-1.2)
    algo = ppo.make_algorithm(cfg, env, env_params)
    for seed in (0, 1):
        got = algo.init(jax.random.key(seed)).params["policy"]
        flat_got = jax.tree_util.tree_flatten_with_path(got)[0]
        flat_saved = jax.tree.leaves(saved)
        for (path_, g), s in zip(flat_got, flat_saved, strict=True):
            want = np.full_like(s, -1.2) if path_[-1].key == "log_std" else s
            np.testing.assert_array_equal(np.asarray(g), want)
    start = algo.init(jax.random.key(0)).params["policy"]
    teacher = ppo.make_teacher(cfg, env, env_params, policy, start)
    rs = init_rollout(env, env_params, policy, jax.random.key(3), 16, teacher)
    student = jax.tree.map(lambda x: x * 0.5, start)  # a student that has moved away from its start
    _, batch, *_ = collect(env, env_params, policy, student, rs, 12, 1.0, 0.99, teacher=teacher)
    pi, _ = policy.sequence(start, policy.initial_carry(16), batch.obs, batch.reset)
    np.testing.assert_allclose(np.asarray(batch.teacher_action), np.asarray(pi.mode()), atol=1e-5)
    pi_student, _ = policy.sequence(student, policy.initial_carry(16), batch.obs, batch.reset)
    assert np.abs(np.asarray(pi_student.mode()) - np.asarray(batch.teacher_action)).max() > 1e-2
    other = ppo.PPOConfig(**{**small, "lstm_size": 8}, init_policy=path)
    with pytest.raises(ValueError, match=r"PPOConfig.init_policy='.*start.msgpack' does not fit this run's network"):
        ppo.make_algorithm(other, env, env_params)
    with pytest.raises(ValueError, match=r"PPOConfig.init_policy='.*missing.msgpack' cannot be read"):
        ppo.make_algorithm(ppo.PPOConfig(init_policy=str(tmp_path / "missing.msgpack")), env, env_params)
    with pytest.raises(ValueError, match=r"PPOConfig.teacher='init_policy' is invalid without init_policy"):
        ppo.PPOConfig(teacher="init_policy")


def test_in_the_critics_warm_up_only_the_critic_head_and_rnd_learn(open_water):
    """agent.critic_warmup=0.5: for the first half of the updates every parameter but the
    critic head's and RND's predictor's is held (the LSTM torso is shared, so the policy's
    actions do not change); after it the whole network learns."""
    env, env_params = open_water
    cfg = ppo.PPOConfig(
        network="lstm",
        lstm_size=16,
        embed=8,
        hidden=(16,),
        num_boats=16,
        rollout_len=8,
        minibatches=4,
        total_steps=16 * 8 * 4,
        use_rnd=True,
        rnd_weight=0.05,
        critic_warmup=0.5,
    )
    algo = ppo.make_algorithm(cfg, env, env_params)
    update = jax.jit(algo.update)
    state = algo.init(jax.random.key(0))
    snapshots = [state.params]
    for _ in range(4):
        state, _ = update(state)
        snapshots.append(state.params)

    def changed(a, b):
        """{'critic': any critic-side leaf changed, 'policy': any other leaf changed}"""
        out = {"critic": False, "policy": False}
        for (path, x), y in zip(jax.tree_util.tree_flatten_with_path(a)[0], jax.tree.leaves(b), strict=True):
            side = "critic" if ppo._critic_side(path) else "policy"
            out[side] |= not np.array_equal(np.asarray(x), np.asarray(y))
        return out

    assert changed(snapshots[0], snapshots[2]) == {"critic": True, "policy": False}
    assert changed(snapshots[2], snapshots[4]) == {"critic": True, "policy": True}
    with pytest.raises(ValueError, match=r"PPOConfig.critic_warmup=1.5 is invalid"):
        ppo.PPOConfig(critic_warmup=1.5)
