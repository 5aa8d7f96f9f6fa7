"""PPO-clip, and LSTM-PPO as PPO with the recurrent actor-critic: the whole algorithm.

Read top to bottom: the config (its defaults are the ``ppo`` preset; :data:`LSTM_PPO` is
the named difference that makes the paper's ``lstm_ppo``), the train state, the typed
minibatch, then :func:`make_algorithm` with the loss, one update (collect, GAE, epochs of
minibatches) and the deterministic policy.

What it uses from where:

- :mod:`usv_jax.agents.networks`: the actor-critics (MLP, LSTM, frame stack) behind one
  :class:`~usv_jax.agents.networks.Policy` interface (``step`` for acting, ``sequence``
  for re-running a minibatch of whole boat sequences from their start carry);
- :mod:`usv_jax.agents.rollout`: ``collect`` (the rollout with time-outs bootstrapped from
  ``final_obs``) and ``gae``, shared with A2C;
- :mod:`usv_jax.agents.curiosity`: RND (optional intrinsic reward with its own value head);
- :mod:`usv_jax.agents.common`: the :class:`~usv_jax.agents.common.Algorithm` contract and
  the Adam-with-clipping optimiser.

LSTM-PPO minibatches are groups of boats keeping whole rollout sequences; the loss re-runs
the LSTM from the carry each boat had at the start of the rollout, with the stored reset
flags, so carries reset exactly where episodes started.  The MLP takes minibatches of
single steps shuffled across time and boats.

Rewards are multiplied by ``reward_scale`` before learning (a fixed scale keeps runs
exactly reproducible and vmappable; the paper's rewards reach about +-300 per episode).
"""

from __future__ import annotations

from collections.abc import Sequence

import chex
import jax
import jax.numpy as jnp
import optax
from flax import struct

from usv_jax import _validation as V
from usv_jax.agents import curiosity, shuffle, start_policy
from usv_jax.agents.colreg_pilot import PILOTS, ColregPilot, standing_on
from usv_jax.agents.colreg_planner import ColregPlanner
from usv_jax.agents.common import Algorithm, UpdateBudget, adam, leaf, static
from usv_jax.agents.distributions import LOG_STD_MAX, LOG_STD_MIN
from usv_jax.agents.near_target_teacher import PICKS as PLANNER_PICKS
from usv_jax.agents.near_target_teacher import NearTargetPlanner
from usv_jax.agents.networks import NETWORKS, build_actor_critic, policy_of
from usv_jax.agents.plan_teacher import PlanTeacher
from usv_jax.agents.rollout import RolloutState, collect, episode_means, gae, init_rollout

_OWNER = "PPOConfig"
# "colreg_plans": PlanTeacher, one scripted plan per scenario of the training pool, read
# from ``teacher_plans`` (an oracle that knows its scenario; the student does not);
# "init_policy": the run's own starting policy, frozen (start_policy.StartPolicyTeacher).
TEACHERS = ("none", *PILOTS, "colreg_plans", "init_policy")


@struct.dataclass
class PPOConfig(UpdateBudget):
    """PPO hyperparameters; the defaults are the ``ppo`` preset (MLP, no curiosity).
    Static fields fix shapes and code paths; the rest are leaves that can be ``vmap``ped
    (one program sweeping learning rates, say)."""

    # 256, not 1024: tuning on the validation suites picked it for PPO and LSTM-PPO (4x the
    # updates for the same env steps; experiments/tune.py).
    num_boats: int = static(256, "parallel boats per seed")
    rollout_len: int = static(32, "env steps per boat per update")
    epochs: int = static(2, "passes over each rollout")
    minibatches: int = static(4, "minibatches per epoch")
    total_steps: int = static(2_000_000, "environment steps per seed, all boats counted")
    network: str = static("mlp", "mlp, lstm or stack (an MLP on the last frame_stack observations)")
    frame_stack: int = static(4, "observations the 'stack' network sees")
    hidden: Sequence[int] = static((128, 128, 128), "hidden layers of the actor and critic MLPs")
    lstm_size: int = static(128, "LSTM cell width")
    embed: int = static(64, "tanh input layer before the LSTM (0: none)")
    log_std_init: float = static(-0.5, "initial log-std of the policy's exploration noise (before tanh)")
    noise_correlation: float = static(
        0.0,
        "AR(1) coefficient of the exploration noise from one step to the next, in [0, 1) (0: white "
        "noise; 0.9: a deviation lasts about 10 steps); each action keeps the policy's distribution "
        "(usv_jax.agents.rollout)",
    )
    anneal_lr: bool = static(True, "decay the learning rate linearly to 0 over the run")
    clip_value: bool = static(True, "clip the value update like the policy ratio")
    normalize_advantage: bool = static(True, "normalise advantages per minibatch")
    use_rnd: bool = static(False, "add RND curiosity (second value head)")
    bootstrap_timeouts: bool = static(
        True, "bootstrap time-outs from V(final_obs); false: treat them as terminations (rejax's rule)"
    )
    teacher: str = static(
        "none",
        "a teacher whose actions the policy also imitates (kickstarting): none, or a pilot of "
        "usv_jax.agents.colreg_pilot.PILOTS (by name; a bad name's error lists them), or "
        "colreg_plans (usv_jax.agents.plan_teacher: the plan of each pool scenario, from teacher_plans), or "
        "init_policy (the policy of init_policy, frozen: fine-tuning that stays near its start)",
    )
    teacher_plans: str = static(
        "", "with teacher=colreg_plans: the JSON file of per-scenario plans (imazu_feasibility.py --pool)"
    )
    teacher_planner_boats: int = static(
        0,
        "with a teacher: boats per rollout step whose label is instead the planning pilot's "
        "(usv_jax.agents.near_target_teacher: boats with a target within teacher_planner_range, chosen "
        "by teacher_planner_pick; the other boats that near get no label); 0: none",
    )
    teacher_planner_range: float = static(
        40.0, "with teacher_planner_boats: the range [m] of the nearest target within which the planner labels"
    )
    teacher_planner_pick: str = static(
        "nearest",
        "with teacher_planner_boats: which boats near a target the planner labels each step: the nearest to "
        "their target, or random (drawn afresh each step, so the labels cover the whole approach)",
    )
    teacher_stand_on_weight: float = static(
        1.0,
        "with a teacher: the imitation error's weight on the steps where own ship stands on (a stand-on "
        "or overtaken encounter latched in the target list: Rule 17's hold, then its extremis turn), "
        "relative to the other steps' 1; 1: a plain mean",
    )
    init_policy: str = static(
        "",
        "a file of policy parameters to start from (usv_jax.agents.start_policy.save; empty: a random "
        "start); the exploration noise is still log_std_init's",
    )
    critic_warmup: float = static(
        0.0,
        "share of the run during which only the critic (and RND) learns and the policy is held: "
        "for a start (init_policy) whose critic was never trained",
    )
    lr: float = leaf(5e-4, "Adam learning rate")
    gamma: float = leaf(0.99, "discount")
    gae_lambda: float = leaf(0.95, "GAE lambda")
    clip_eps: float = leaf(0.2, "PPO clip range (also for the value clip)")
    ent_coef: float = leaf(0.0, "entropy bonus weight")
    vf_coef: float = leaf(0.5, "value loss weight")
    max_grad_norm: float = leaf(0.5, "global gradient-norm clip")
    reward_scale: float = leaf(0.01, "multiplies env rewards before learning")
    rnd_weight: float = leaf(0.0, "weight of the intrinsic advantage")
    rnd_gamma: float = leaf(0.99, "discount of the intrinsic return")
    rnd_coef: float = leaf(1.0, "weight of the RND predictor loss")
    teacher_coef: float = leaf(1.0, "weight of the imitation loss at the start (with a teacher)")
    teacher_anneal: float = leaf(0.5, "share of the run over which the imitation weight falls linearly to 0")

    def __post_init__(self):
        V.integers(
            _OWNER,
            self,
            ("num_boats", "rollout_len", "epochs", "minibatches", "total_steps", "lstm_size", "frame_stack"),
        )
        if self.teacher not in TEACHERS:
            raise ValueError(f"{_OWNER}.teacher={self.teacher!r} is invalid: choose one of {TEACHERS}")
        if (self.teacher == "colreg_plans") != bool(self.teacher_plans):
            raise ValueError(
                f"{_OWNER}.teacher_plans={self.teacher_plans!r} is invalid with teacher={self.teacher!r}: "
                "give a plan file exactly when teacher=colreg_plans"
            )
        V.integers(_OWNER, self, ("teacher_planner_boats",), minimum=0)
        V.in_range(_OWNER, "teacher_planner_boats", self.teacher_planner_boats, 0, self.num_boats)
        V.positive(_OWNER, "teacher_planner_range", self.teacher_planner_range)
        if self.teacher_planner_pick not in PLANNER_PICKS:
            raise ValueError(
                f"{_OWNER}.teacher_planner_pick={self.teacher_planner_pick!r} is invalid: choose one of {PLANNER_PICKS}"
            )
        if self.teacher_planner_boats and self.teacher == "none":
            raise ValueError(
                f"{_OWNER}.teacher_planner_boats={self.teacher_planner_boats} is invalid with teacher='none': "
                "the planner relabels a teacher's labels near targets, so name a teacher (e.g. init_policy)"
            )
        if self.teacher == "init_policy" and not self.init_policy:
            raise ValueError(
                f"{_OWNER}.teacher={self.teacher!r} is invalid without init_policy: name the starting policy's file"
            )
        if self.network not in NETWORKS:
            raise ValueError(f"{_OWNER}.network={self.network!r} is invalid: choose one of {NETWORKS}")
        V.in_range(_OWNER, "log_std_init", self.log_std_init, LOG_STD_MIN, LOG_STD_MAX)
        if self.network == "stack" and self.frame_stack < 2:
            raise ValueError(f"{_OWNER}.frame_stack={self.frame_stack} is invalid: network='stack' needs >= 2")
        group = self.num_boats if self.recurrent else self.num_boats * self.rollout_len
        if group % self.minibatches:
            raise ValueError(
                f"{_OWNER}.minibatches={self.minibatches} is invalid: must divide "
                f"{'num_boats' if self.recurrent else 'num_boats * rollout_len'}={group}"
            )
        self._check_budget(_OWNER)
        for name in ("lr", "max_grad_norm", "reward_scale"):
            V.positive(_OWNER, name, getattr(self, name))
        for name in ("gamma", "gae_lambda", "rnd_gamma"):
            V.in_range(_OWNER, name, getattr(self, name), 0.0, 1.0)
        for name in ("clip_eps", "ent_coef", "vf_coef", "rnd_weight", "rnd_coef", "teacher_coef"):
            V.non_negative(_OWNER, name, getattr(self, name))
        V.positive(_OWNER, "teacher_anneal", self.teacher_anneal)
        V.positive(_OWNER, "teacher_stand_on_weight", self.teacher_stand_on_weight)
        if self.teacher_stand_on_weight != 1.0 and self.teacher == "none":
            raise ValueError(
                f"{_OWNER}.teacher_stand_on_weight={self.teacher_stand_on_weight} is invalid with teacher='none': "
                "it weighs the imitation loss, which needs a teacher"
            )
        V.in_range(_OWNER, "critic_warmup", self.critic_warmup, 0.0, 1.0)
        V.in_range(_OWNER, "noise_correlation", self.noise_correlation, 0.0, 1.0, high_open=True)

    @property
    def replay_ratio(self) -> float:
        """Times each collected transition is learned from (once per epoch)."""
        return float(self.epochs)

    @property
    def gradient_steps_per_update(self) -> int:
        return self.epochs * self.minibatches

    @property
    def recurrent(self) -> bool:
        """Whether the network carries state over time (minibatches keep whole sequences)."""
        return self.network != "mlp"


# The paper's LSTM-PPO: the recurrent actor-critic, with RND curiosity.
LSTM_PPO = {"network": "lstm", "use_rnd": True, "rnd_weight": 0.05}


@struct.dataclass
class PPOState:
    params: dict  # {"policy": ..., "rnd": predictor params (only with RND)}
    opt_state: object
    rollout: RolloutState
    rnd: object  # curiosity.RNDState or None
    update: jax.Array  # [] int32 updates done
    env_steps: jax.Array  # [] int32


@struct.dataclass
class Transitions:
    """What the loss reads of a rollout: time-major ``[T, B, ...]``, or flat ``[N, ...]``
    once the MLP path has shuffled single steps."""

    obs: jax.Array
    raw_action: jax.Array  # pre-tanh action
    log_prob: jax.Array  # of raw_action under the behaviour policy
    value: jax.Array  # [..., V] behaviour critic
    reset: jax.Array  # obs starts an episode
    advantage: jax.Array
    target: jax.Array  # [..., V] value targets
    teacher_action: jax.Array = None  # [..., A] the teacher's action (None without a teacher)
    rnd_target: jax.Array = None  # [..., F] RND's target features of obs (None without RND)


@struct.dataclass
class Minibatch:
    data: Transitions
    start_carry: object  # carry of each boat at the rollout's start (None for the MLP)


def actor_critic(cfg: PPOConfig, action_size: int, obs_size: int):
    """The network of ``cfg`` (with a second, intrinsic value head when RND is on)."""
    num_values = 2 if cfg.use_rnd else 1
    return build_actor_critic(
        cfg.network,
        action_size,
        obs_size,
        cfg.hidden,
        num_values,
        cfg.lstm_size,
        cfg.embed,
        cfg.frame_stack,
        cfg.log_std_init,
    )


def start_params(cfg: PPOConfig, policy, obs_size: int):
    """The policy parameters of ``cfg.init_policy`` (None for a random start), read once
    on the host and checked against ``policy``'s."""
    if not cfg.init_policy:
        return None
    return start_policy.load(cfg.init_policy, policy.init(jax.random.key(0), obs_size), cfg.log_std_init)


def make_teacher(cfg: PPOConfig, env, env_params, policy=None, start=None):
    """The teacher of ``cfg.teacher`` for ``env`` (None without one); ``policy`` and its
    ``start`` parameters for ``teacher="init_policy"``."""
    if cfg.teacher == "none":
        return None
    if cfg.teacher == "init_policy":
        teacher = start_policy.StartPolicyTeacher(policy, start)
    elif cfg.teacher == "colreg_plans":
        teacher = PlanTeacher.from_file(cfg.teacher_plans, env, env_params)
    else:
        teacher = ColregPilot.named(cfg.teacher, env, env_params)
    if cfg.teacher_planner_boats:
        try:
            planner = ColregPlanner.for_env(env, env_params, commit=False)
        except ValueError as e:  # name the setting that asked for the planner
            raise ValueError(f"{_OWNER}.teacher_planner_boats={cfg.teacher_planner_boats}: {e}") from None
        teacher = NearTargetPlanner(
            teacher, planner, cfg.teacher_planner_boats, cfg.teacher_planner_range, cfg.teacher_planner_pick
        )
    return teacher


def imitation_loss(err, weight=None):
    """The kickstarting loss from the per-step squared errors ``err`` [...] of the policy's
    mode action to the teacher's label: their mean, or with per-step weights ``weight``
    (0 where a step has no label) the weighted mean (0 where no step has any weight)."""
    if weight is None:
        return jnp.mean(err)
    return jnp.sum(weight * err) / jnp.maximum(jnp.sum(weight), 1.0)


def _critic_side(path) -> bool:
    """Whether the parameter at ``path`` is the critic head's or RND's (what learns in the
    critic's warm-up)."""
    keys = [getattr(k, "key", None) for k in path]
    return keys[0] == "rnd" or "critic" in keys


def make_algorithm(cfg: PPOConfig, env, env_params) -> Algorithm:
    obs_size, B, T, M = env.observation_size, cfg.num_boats, cfg.rollout_len, cfg.minibatches
    policy = policy_of(actor_critic(cfg, env.action_size, obs_size))
    rnd_net = curiosity.RNDNet()
    tx = adam(cfg.lr, cfg.max_grad_norm, cfg.num_updates * cfg.epochs * M, cfg.anneal_lr)
    stands_on = None
    if cfg.teacher_stand_on_weight != 1.0:  # static
        stands_on = standing_on(env)
        if stands_on is None:
            raise ValueError(
                f"{_OWNER}.teacher_stand_on_weight={cfg.teacher_stand_on_weight} needs env obs_mode='ego' and a "
                f"target list with encounter types (here obs_mode={env.obs_mode!r}, target_obs={env.target_obs!r})"
            )
    start = start_params(cfg, policy, obs_size)
    teacher = make_teacher(cfg, env, env_params, policy, start)

    def init(key) -> PPOState:
        k_net, k_rnd, k_roll = jax.random.split(key, 3)
        params = {"policy": policy.init(k_net, obs_size) if start is None else start}
        rnd_state = None
        if cfg.use_rnd:
            params["rnd"], rnd_state = curiosity.init_rnd(k_rnd, obs_size, B, rnd_net)
        rollout = init_rollout(env, env_params, policy, k_roll, B, teacher, cfg.noise_correlation)
        return PPOState(params, tx.init(params), rollout, rnd_state, jnp.int32(0), jnp.int32(0))

    def loss_fn(params, mb: Minibatch, teacher_weight):
        d = mb.data
        pi, values = policy.sequence(params["policy"], mb.start_carry, d.obs, d.reset)
        log_prob = pi.log_prob_raw(d.raw_action)
        adv = d.advantage
        if cfg.normalize_advantage:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        log_ratio = log_prob - d.log_prob
        ratio = jnp.exp(log_ratio)
        clipped = jnp.clip(ratio, 1.0 - cfg.clip_eps, 1.0 + cfg.clip_eps)
        policy_loss = -jnp.mean(jnp.minimum(ratio * adv, clipped * adv))
        chex.assert_equal_shape([values, d.target, d.value])  # [..., V] each, V = 2 with RND
        chex.assert_equal_shape([log_prob, d.log_prob, d.advantage])
        v_err = (values - d.target) ** 2
        if cfg.clip_value:
            v_clip = d.value + jnp.clip(values - d.value, -cfg.clip_eps, cfg.clip_eps)
            v_err = jnp.maximum(v_err, (v_clip - d.target) ** 2)
        value_loss = 0.5 * jnp.mean(v_err)
        entropy = jnp.mean(pi.entropy())
        total = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy
        rnd_loss = jnp.float32(0.0)
        if cfg.use_rnd:
            rnd_loss = jnp.mean(curiosity.prediction_error(rnd_net, params["rnd"], d.rnd_target, d.obs))
            total = total + cfg.rnd_coef * rnd_loss
        approx_kl = jnp.mean((ratio - 1.0) - log_ratio)
        info = {
            "policy_loss": policy_loss,
            "value_loss": value_loss,
            "entropy": entropy,
            "approx_kl": approx_kl,
            "clip_fraction": jnp.mean(jnp.abs(ratio - 1.0) > cfg.clip_eps),
            "rnd_loss": rnd_loss,
        }
        if teacher is not None:  # kickstarting: the squared distance of the policy's mode action
            label = d.teacher_action
            if cfg.teacher_planner_boats:  # static: NaN labels are "no label" (near_target_teacher)
                labelled = ~jnp.isnan(label[..., 0])
                label = jnp.nan_to_num(label)  # before the difference, so that no NaN reaches the gradient
            err = jnp.sum((pi.mode() - label) ** 2, -1)
            weight = None  # static below: None is the plain mean
            if stands_on is not None:
                weight = jnp.where(stands_on(d.obs), cfg.teacher_stand_on_weight, 1.0)
            if cfg.teacher_planner_boats:
                weight = jnp.where(labelled, 1.0 if weight is None else weight, 0.0)
            info["teacher_loss"] = imitation_loss(err, weight)
            total = total + teacher_weight * info["teacher_loss"]
        return total, info

    def minibatches(key, data: Transitions, start_carry) -> Minibatch:
        """``M`` minibatches stacked on a leading axis: groups of whole boat sequences for a
        recurrent network, shuffled single steps for the MLP."""
        if cfg.recurrent:
            perm = shuffle.permutation(key, B)
            split_boats = lambda x: jnp.swapaxes(x[:, perm].reshape(T, M, B // M, *x.shape[2:]), 0, 1)  # noqa: E731
            carry = jax.tree.map(lambda c: c[perm].reshape(M, B // M, *c.shape[1:]), start_carry)
            return Minibatch(jax.tree.map(split_boats, data), carry)
        perm = shuffle.permutation(key, B * T)
        split_steps = lambda x: x.reshape(B * T, *x.shape[2:])[perm].reshape(M, B * T // M, *x.shape[2:])  # noqa: E731
        return Minibatch(jax.tree.map(split_steps, data), None)

    def update(state: PPOState):
        params = state.params
        rnd_target = state.rnd.target_params if cfg.use_rnd else None
        bonus_fn = None
        if cfg.use_rnd:
            bonus_fn = lambda o: curiosity.novelty(rnd_net, params["rnd"], rnd_target, o)  # noqa: E731

        # 1. Collect T steps of every boat with the current policy.
        rollout, batch, last_values, start_carry, stats = collect(
            env,
            env_params,
            policy,
            params["policy"],
            state.rollout,
            T,
            cfg.reward_scale,
            cfg.gamma,
            bonus_fn,
            cfg.bootstrap_timeouts,
            teacher,
            cfg.noise_correlation,
        )

        # 2. Advantages: extrinsic GAE, plus the weighted non-episodic intrinsic one with RND.
        adv, target = gae(batch.value[..., 0], last_values[:, 0], batch.reward, batch.done, cfg.gamma, cfg.gae_lambda)
        targets = target[..., None]
        rnd_state, bonus_mean = state.rnd, jnp.float32(0.0)
        if cfg.use_rnd:
            bonus, rnd_state = curiosity.normalise(state.rnd, batch.bonus, cfg.rnd_gamma)
            adv_i, target_i = gae(
                batch.value[..., 1], last_values[:, 1], bonus, jnp.zeros_like(batch.done), cfg.rnd_gamma, cfg.gae_lambda
            )
            adv = adv + cfg.rnd_weight * adv_i
            targets = jnp.stack([target, target_i], -1)
            bonus_mean = jnp.mean(bonus)
        data = Transitions(
            batch.obs,
            batch.raw_action,
            batch.log_prob,
            batch.value,
            batch.reset,
            adv,
            targets,
            batch.teacher_action,
            # The target network is fixed: its features of the batch once, not per minibatch.
            curiosity.target_features(rnd_net, rnd_target, batch.obs) if cfg.use_rnd else None,
        )
        teacher_weight = None
        if teacher is not None:
            progress = state.update.astype(jnp.float32) / (cfg.teacher_anneal * cfg.num_updates)
            teacher_weight = cfg.teacher_coef * jnp.clip(1.0 - progress, 0.0, 1.0)
        # In the critic's warm-up only the critic head (and RND's predictor) learn: every other
        # gradient is multiplied by 0, so nothing the policy computes changes (the LSTM torso
        # is shared).  Static, so that runs without a warm-up compile the same program as before.
        if cfg.critic_warmup > 0:
            policy_on = (state.update >= cfg.critic_warmup * cfg.num_updates).astype(jnp.float32)

        # 3. Epochs of minibatch gradient steps.
        def minibatch_step(carry, mb: Minibatch):
            params, opt_state = carry
            grads, info = jax.grad(loss_fn, has_aux=True)(params, mb, teacher_weight)
            if cfg.critic_warmup > 0:
                grads = jax.tree_util.tree_map_with_path(
                    lambda path, g: g if _critic_side(path) else g * policy_on, grads
                )
            updates, opt_state = tx.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), info

        def epoch(carry, key):
            return jax.lax.scan(minibatch_step, carry, minibatches(key, data, start_carry))

        key, k_epochs = jax.random.split(rollout.key)
        rollout = rollout.replace(key=key)
        (params, opt_state), infos = jax.lax.scan(
            epoch, (params, state.opt_state), jax.random.split(k_epochs, cfg.epochs)
        )

        env_steps = state.env_steps + B * T
        metrics = {k: jnp.mean(v) for k, v in infos.items()}
        metrics.update(episode_means(stats), intrinsic_bonus=bonus_mean, env_steps=env_steps)
        if teacher is not None:
            metrics["teacher_weight"] = teacher_weight
        return PPOState(params, opt_state, rollout, rnd_state, state.update + 1, env_steps), metrics

    def act(policy_params, carry, obs, reset):
        carry, pi, _ = policy.step(policy_params, carry, obs, reset)
        return carry, pi.mode()

    return Algorithm(
        init, update, act, policy.initial_carry, cfg.num_updates, cfg.steps_per_update, lambda s: s.params["policy"]
    )
