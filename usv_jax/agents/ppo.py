"""PPO-clip with an MLP or an LSTM actor-critic, and A2C from the same code.

LSTM-PPO is this PPO with :class:`~usv_jax.agents.networks.LSTMActorCritic`:
minibatches are groups of boats keeping whole rollout sequences; the loss re-runs the LSTM
from the carry each boat had at the start of the rollout, with the stored reset flags, so
carries reset exactly where episodes started.  The MLP takes minibatches of single steps
shuffled across time and boats.

A2C (``loss="a2c"``) shares the rollout, GAE and update code: one epoch, one minibatch,
the vanilla policy gradient -A log pi and no clipping (see :mod:`usv_jax.agents.a2c`).

Rewards are multiplied by ``reward_scale`` before learning (a fixed scale keeps runs
exactly reproducible and vmappable; the paper's rewards reach about +-300 per episode).
With ``use_rnd`` the critic gets a second (intrinsic) value head, see
:mod:`usv_jax.agents.curiosity`.
"""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
from flax import struct

from usv_jax import _validation as V
from usv_jax.agents import curiosity
from usv_jax.agents.common import Algorithm, UpdateBudget, adam
from usv_jax.agents.networks import ActorCritic, FrameStackActorCritic, LSTMActorCritic, init_network
from usv_jax.agents.rollout import RolloutState, collect, episode_means, gae, init_rollout

_OWNER = "PPOConfig"
NETWORKS = ("lstm", "mlp", "stack")
static = lambda default: struct.field(pytree_node=False, default=default)  # noqa: E731


@struct.dataclass
class PPOConfig(UpdateBudget):
    """PPO / A2C hyperparameters.  Static fields fix shapes and code paths; the rest are
    leaves that can be ``vmap``ped (one program sweeping learning rates, say)."""

    num_boats: int = static(256)
    rollout_len: int = static(64)  # steps per boat per update
    epochs: int = static(4)
    minibatches: int = static(4)
    total_steps: int = static(2_000_000)  # environment steps, all boats counted
    network: str = static("lstm")  # "lstm", "mlp" or "stack" (MLP on the last frame_stack observations)
    frame_stack: int = static(4)
    hidden: Sequence[int] = static((128, 128, 128))
    lstm_size: int = static(128)
    embed: int = static(128)
    loss: str = static("ppo")  # "ppo" or "a2c"
    anneal_lr: bool = static(True)
    clip_value: bool = static(True)
    normalize_advantage: bool = static(True)
    use_rnd: bool = static(False)
    lr: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    reward_scale: float = 0.01
    rnd_weight: float = 0.0
    rnd_gamma: float = 0.99
    rnd_coef: float = 1.0  # weight of the predictor loss

    def __post_init__(self):
        V.integers(_OWNER, self, ("num_boats", "rollout_len", "epochs", "minibatches", "total_steps", "lstm_size",
                                  "frame_stack"))
        if self.network not in NETWORKS:
            raise ValueError(f"{_OWNER}.network={self.network!r} is invalid: choose one of {NETWORKS}")
        if self.network == "stack" and self.frame_stack < 2:
            raise ValueError(f"{_OWNER}.frame_stack={self.frame_stack} is invalid: network='stack' needs >= 2")
        if self.loss not in ("ppo", "a2c"):
            raise ValueError(f"{_OWNER}.loss={self.loss!r} is invalid: choose 'ppo' or 'a2c'")
        group = self.num_boats if self.recurrent else self.num_boats * self.rollout_len
        if group % self.minibatches:
            raise ValueError(f"{_OWNER}.minibatches={self.minibatches} is invalid: must divide "
                             f"{'num_boats' if self.recurrent else 'num_boats * rollout_len'}={group}")
        self._check_budget(_OWNER)
        for name in ("lr", "max_grad_norm", "reward_scale"):
            V.positive(_OWNER, name, getattr(self, name))
        for name in ("gamma", "gae_lambda", "rnd_gamma"):
            V.in_range(_OWNER, name, getattr(self, name), 0.0, 1.0)
        for name in ("clip_eps", "ent_coef", "vf_coef", "rnd_weight", "rnd_coef"):
            V.non_negative(_OWNER, name, getattr(self, name))

    @property
    def recurrent(self) -> bool:
        """Whether the network carries state over time (minibatches keep whole sequences)."""
        return self.network != "mlp"


@struct.dataclass
class PPOState:
    params: dict  # {"policy": ..., "rnd": predictor params (only with RND)}
    opt_state: object
    rollout: RolloutState
    rnd: object  # curiosity.RNDState or None
    update: jax.Array  # [] int32 updates done
    env_steps: jax.Array  # [] int32


def build_network(cfg: PPOConfig, action_size: int, obs_size: int):
    num_values = 2 if cfg.use_rnd else 1
    if cfg.network == "lstm":
        return LSTMActorCritic(action_size, tuple(cfg.hidden), num_values, cfg.lstm_size, cfg.embed)
    if cfg.network == "stack":
        return FrameStackActorCritic(action_size, tuple(cfg.hidden), num_values, cfg.frame_stack, obs_size)
    return ActorCritic(action_size, tuple(cfg.hidden), num_values)


def make_algorithm(cfg: PPOConfig, env, env_params) -> Algorithm:
    net = build_network(cfg, env.action_size, env.observation_size)
    rnd_net = curiosity.RNDNet()
    obs_size = env.observation_size
    n_opt_steps = cfg.num_updates * cfg.epochs * cfg.minibatches
    B, T = cfg.num_boats, cfg.rollout_len

    def tx():
        return adam(cfg.lr, cfg.max_grad_norm, n_opt_steps, cfg.anneal_lr)

    def init(key) -> PPOState:
        k_net, k_rnd, k_roll = jax.random.split(key, 3)
        params = {"policy": init_network(net, k_net, obs_size)}
        rnd_state = None
        if cfg.use_rnd:
            params["rnd"], rnd_state = curiosity.init_rnd(k_rnd, obs_size, B, rnd_net)
        rs = init_rollout(env, env_params, net, k_roll, B)
        return PPOState(params, tx().init(params), rs, rnd_state, jnp.int32(0), jnp.int32(0))

    def loss_fn(params, mb, rnd_target):
        _, pi, values = net.apply(params["policy"], mb["carry"], mb["obs"], mb["reset"])
        log_prob = pi.log_prob_raw(mb["raw_action"])
        adv = mb["advantage"]
        if cfg.normalize_advantage:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        log_ratio = log_prob - mb["log_prob"]
        ratio = jnp.exp(log_ratio)
        if cfg.loss == "ppo":
            clipped = jnp.clip(ratio, 1.0 - cfg.clip_eps, 1.0 + cfg.clip_eps)
            policy_loss = -jnp.mean(jnp.minimum(ratio * adv, clipped * adv))
        else:
            policy_loss = -jnp.mean(log_prob * adv)
        v_err = (values - mb["target"]) ** 2
        if cfg.clip_value and cfg.loss == "ppo":
            v_clip = mb["value"] + jnp.clip(values - mb["value"], -cfg.clip_eps, cfg.clip_eps)
            v_err = jnp.maximum(v_err, (v_clip - mb["target"]) ** 2)
        value_loss = 0.5 * jnp.mean(v_err)
        entropy = jnp.mean(pi.entropy())
        total = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy
        rnd_loss = jnp.float32(0.0)
        if cfg.use_rnd:
            rnd_loss = jnp.mean(curiosity.novelty(rnd_net, params["rnd"], rnd_target, mb["obs"]))
            total = total + cfg.rnd_coef * rnd_loss
        approx_kl = jnp.mean((ratio - 1.0) - log_ratio)
        return total, {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy,
                       "approx_kl": approx_kl, "clip_fraction": jnp.mean(jnp.abs(ratio - 1.0) > cfg.clip_eps),
                       "rnd_loss": rnd_loss}

    def update(state: PPOState):
        params = state.params
        rnd_target = state.rnd.target_params if cfg.use_rnd else None
        bonus_fn = None
        if cfg.use_rnd:
            bonus_fn = lambda o: curiosity.novelty(rnd_net, params["rnd"], rnd_target, o)  # noqa: E731
        rs, batch, last_values, start_carry, stats = collect(
            env, env_params, net, params["policy"], state.rollout, T, cfg.reward_scale, cfg.gamma, bonus_fn)
        adv, target = gae(batch.value[..., 0], last_values[:, 0], batch.reward, batch.done,
                          cfg.gamma, cfg.gae_lambda)
        targets = target[..., None]
        rnd_state, bonus_mean = state.rnd, jnp.float32(0.0)
        if cfg.use_rnd:
            bonus, rnd_state = curiosity.normalise(state.rnd, batch.bonus, cfg.rnd_gamma)
            adv_i, target_i = gae(batch.value[..., 1], last_values[:, 1], bonus, jnp.zeros_like(batch.done),
                                  cfg.rnd_gamma, cfg.gae_lambda)
            adv = adv + cfg.rnd_weight * adv_i
            targets = jnp.stack([target, target_i], -1)
            bonus_mean = jnp.mean(bonus)
        data = {"obs": batch.obs, "raw_action": batch.raw_action, "log_prob": batch.log_prob,
                "value": batch.value, "reset": batch.reset, "advantage": adv, "target": targets}

        def epoch(carry, key):
            params, opt_state = carry
            if cfg.recurrent:  # minibatch over boats, whole sequences
                perm = jax.random.permutation(key, B)
                mbs = jax.tree.map(lambda x: jnp.swapaxes(
                    x[:, perm].reshape(T, cfg.minibatches, B // cfg.minibatches, *x.shape[2:]), 0, 1), data)
                mbs["carry"] = jax.tree.map(
                    lambda c: c[perm].reshape(cfg.minibatches, B // cfg.minibatches, *c.shape[1:]), start_carry)
            else:  # minibatch over single steps, as a length-1 "time" axis
                perm = jax.random.permutation(key, B * T)
                n = B * T // cfg.minibatches
                mbs = jax.tree.map(lambda x: x.reshape(B * T, *x.shape[2:])[perm].reshape(
                    cfg.minibatches, 1, n, *x.shape[2:]), data)
                mbs["carry"] = jnp.zeros((cfg.minibatches, n, 1))

            def minibatch(carry, mb):
                params, opt_state = carry
                grads, info = jax.grad(loss_fn, has_aux=True)(params, mb, rnd_target)
                updates, opt_state = tx().update(grads, opt_state, params)
                params = jax.tree.map(lambda p, u: p + u, params, updates)
                return (params, opt_state), info

            return jax.lax.scan(minibatch, (params, opt_state), mbs)

        key, k_epochs = jax.random.split(rs.key)
        rs = rs.replace(key=key)
        (params, opt_state), infos = jax.lax.scan(epoch, (params, state.opt_state),
                                                  jax.random.split(k_epochs, cfg.epochs))
        metrics = {k: jnp.mean(v) for k, v in infos.items()}
        metrics.update(episode_means(stats))
        metrics["intrinsic_bonus"] = bonus_mean
        env_steps = state.env_steps + B * T
        metrics["env_steps"] = env_steps
        new_state = PPOState(params, opt_state, rs, rnd_state, state.update + 1, env_steps)
        return new_state, metrics

    def act(policy_params, carry, obs, reset):
        carry, pi, _ = net.apply(policy_params, carry, obs[None], reset[None])
        return carry, pi.mode()[0]

    return Algorithm(init, update, act, net.initialize_carry, cfg.num_updates, cfg.steps_per_update,
                     lambda s: s.params["policy"])
