"""Imitation of a scripted pilot from demonstrations labelled once: behaviour cloning and
DAgger (Ross, Gordon & Bagnell 2011, AISTATS) for a recurrent policy.

Kickstarting (``PPOConfig.teacher``) asks the teacher for a label at every step of every
rollout, which a costly teacher cannot afford: the planning pilot
(:class:`usv_jax.agents.colreg_planner.ColregPlanner`) labels about 67 boat-steps/s on a
2-core CPU, against tens of thousands for the env (``experiments/bench_teachers.py``).
Here the teacher labels each pool scenario once per round instead:

- :func:`label_episodes` sails one episode from each of the given pool scenarios
  (``env.reset_to``) and records every observation with the teacher's action on it.  In
  round 0 the teacher sails (its own demonstrations); in a DAgger round the student sails
  (its deterministic action) while the teacher, run alongside on the same observations,
  labels what it would do there, so the data covers the states the student reaches.
- :func:`fit` fits the policy's deterministic action (``pi.mode()``, the action the
  evaluator sails) to the labels by squared error (:func:`error`), over whole episodes
  from their first step (the recurrent carry starts at zero, as in the env), steps after
  an episode's end masked out, with Adam behind a clipped gradient norm, stopping early
  on held-out episodes when given them.

The policy is any :class:`usv_jax.agents.networks.Policy` (the LSTM-PPO network here), so
what comes out is that algorithm's policy parameters: it sails in the evaluator as a
trained run's would.  The value heads get no gradient.  The teacher is an object with the
evaluator's pilot interface (``init_carry(n)``, ``act(params, carry, obs, reset,
env_state) -> (carry, action)``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct


@struct.dataclass
class Demonstrations:
    """Labelled episodes, time-major: ``obs`` [T, N, D]; ``reset`` [T, N] (True at each
    episode's first step); ``action`` [T, N, A] the teacher's label on each observation;
    ``valid`` [T, N] the step lies within the episode (its last step included); ``weight``
    [T, N] (optional) how much each step counts in the fit (1 where None)."""

    obs: jax.Array
    reset: jax.Array
    action: jax.Array
    valid: jax.Array
    weight: jax.Array = None

    @property
    def steps(self) -> int:
        """Labelled steps (within episodes)."""
        return int(np.asarray(self.valid).sum())

    def episodes(self, cols) -> Demonstrations:
        """The episodes ``cols`` (indices, a slice or a boolean mask over N)."""
        return jax.tree.map(lambda x: x[:, cols], self)

    def concatenate(self, other: Demonstrations) -> Demonstrations:
        """Both sets of episodes side by side (the shorter padded with invalid steps)."""
        T = max(self.obs.shape[0], other.obs.shape[0])

        def pad(x, value):
            x = np.asarray(x)
            return np.concatenate([x, np.full((T - x.shape[0], *x.shape[1:]), value, x.dtype)], 0)

        if (self.weight is None) != (other.weight is None):
            raise ValueError("Demonstrations.concatenate: both sets need a weight, or neither")
        fields = ("obs", "reset", "action", "valid") + (() if self.weight is None else ("weight",))
        fill = {"obs": 0.0, "reset": False, "action": 0.0, "valid": False, "weight": 0.0}
        joined = {
            f: np.concatenate([pad(getattr(self, f), fill[f]), pad(getattr(other, f), fill[f])], 1) for f in fields
        }
        return Demonstrations(**joined)


def make_labeller(env, env_params, teacher, n_boats: int, student_act=None):
    """Jitted ``label(indices [n_boats] int, student_params, key) -> Demonstrations`` of one
    episode from each pool scenario ``indices``, at most ``env_params.max_steps`` steps
    (the loop stops once every episode has ended).  ``student_act``, an ``(act,
    init_carry)`` pair with an algorithm's ``act(params, carry, obs, reset) -> (carry,
    action)``, sails instead of the teacher (which still labels every observation);
    ``student_params`` are its parameters (ignored without a student)."""
    steps = int(env_params.max_steps)

    @jax.jit
    def label(indices, student_params, key):
        obs, state = jax.vmap(env.reset_to, in_axes=(0, None))(indices, env_params)
        t_carry = teacher.init_carry(n_boats)
        s_carry = None if student_act is None else student_act[1](n_boats)
        reset = jnp.ones((n_boats,), bool)
        alive = jnp.ones((n_boats,), bool)
        example = jnp.zeros((steps, *obs.shape), obs.dtype)
        rec = Demonstrations(
            example,
            jnp.zeros((steps, n_boats), bool),
            jnp.zeros((steps, n_boats, env.action_size), jnp.float32),
            jnp.zeros((steps, n_boats), bool),
        )

        def more(loop):
            t, c, _ = loop
            return (t < steps) & jnp.any(c[5])  # c[5]: alive

        def advance(loop):
            t, (obs, state, t_carry, s_carry, reset, alive, key), rec = loop
            key, k_env = jax.random.split(key)
            t_carry, label_action = teacher.act(None, t_carry, obs, reset, state)
            action = label_action
            if student_act is not None:
                s_carry, action = student_act[0](student_params, s_carry, obs, reset)
            obs_next, state, _, _, _, info = env.step_batch(k_env, state, action, env_params)
            rec = Demonstrations(
                rec.obs.at[t].set(obs),
                rec.reset.at[t].set(reset),
                rec.action.at[t].set(label_action),
                rec.valid.at[t].set(alive),
            )
            c = (obs_next, state, t_carry, s_carry, info["done"], alive & ~info["done"], key)
            return t + 1, c, rec

        init = (obs, state, t_carry, s_carry, reset, alive, key)
        _, _, rec = jax.lax.while_loop(more, advance, (jnp.int32(0), init, rec))
        return rec

    return label


def label_episodes(env, env_params, teacher, indices, key, chunk: int = 64, student=None, student_params=None):
    """:func:`make_labeller` over ``indices`` (pool scenario indices) in chunks of
    ``chunk`` boats (the last padded by repeating, the padding dropped); ``student`` an
    ``(act, init_carry)`` pair that sails instead of the teacher.  Returns numpy
    :class:`Demonstrations` trimmed to the longest episode."""
    indices = np.asarray(indices, np.int32)
    chunk = min(chunk, indices.size)
    label = make_labeller(env, env_params, teacher, chunk, student)
    parts = []
    for start in range(0, indices.size, chunk):
        idx = indices[start : start + chunk]
        padded = np.resize(idx, chunk)
        key, k = jax.random.split(key)
        d = jax.tree.map(np.asarray, label(jnp.asarray(padded), student_params, k))
        parts.append(d.episodes(slice(idx.size)))
    out = parts[0]
    for p in parts[1:]:
        out = out.concatenate(p)
    last = int(np.flatnonzero(out.valid.any(1)).max()) + 1
    return jax.tree.map(lambda x: x[:last], out)


LOSSES = ("l2", "l1")  # squared error (fits the labels' mean), absolute error (their median)


def _loss_of(loss: str, caller: str):
    """The per-entry error of :data:`LOSSES` ``loss``; a clear error naming ``caller`` else."""
    if loss not in LOSSES:
        raise ValueError(f"{caller}: loss={loss!r} is invalid: choose one of {LOSSES}")
    return jnp.square if loss == "l2" else jnp.abs


def error(policy, params, demos: Demonstrations, loss: str = "l2"):
    """Mean over the steps within episodes (weighted by ``demos.weight`` where given) of the
    squared (``loss="l2"``) or absolute (``"l1"``) error between the policy's deterministic
    action and the label (summed over the action's entries), the carry run through each
    episode from its first step."""
    pi, _ = policy.sequence(params, policy.initial_carry(demos.obs.shape[1]), demos.obs, demos.reset)
    err = jnp.sum(_loss_of(loss, "imitation.error")(pi.mode() - demos.action), -1)
    w = demos.valid.astype(jnp.float32)
    if demos.weight is not None:
        w = w * demos.weight
    return jnp.sum(err * w) / jnp.maximum(jnp.sum(w), 1.0)


def fit(
    policy,
    params,
    demos: Demonstrations,
    key,
    updates: int,
    batch: int = 32,
    lr: float = 1e-3,
    max_grad_norm: float = 1.0,
    holdout: Demonstrations | None = None,
    eval_every: int = 50,
    loss: str = "l2",
):
    """``updates`` Adam steps on :func:`error`, each on ``batch`` episodes drawn at random
    from ``demos`` (whole episodes from their first step).  With ``holdout`` (episodes
    never fitted), its error is measured before the first step and every ``eval_every``
    steps, and the parameters with the lowest are returned (early stopping: with a few
    hundred episodes a recurrent policy memorises its labels long before its error on new
    ones stops falling).  Returns (params, per-step loss [updates], held-out errors
    [(steps done, error)], empty without ``holdout``).  ``loss`` (:data:`LOSSES`) is the
    error fitted and held out: ``"l1"`` fits the labels' conditional median where ``"l2"``
    fits their mean, so a manoeuvre whose moment the observation does not fix exactly is
    learnt as a turn at its median moment, not as the early, gradual turn that averages
    the labels' steps."""
    _loss_of(loss, "imitation.fit")  # refused before anything is compiled
    if holdout is not None and (eval_every < 1 or updates % eval_every):
        raise ValueError(
            f"imitation.fit: eval_every={eval_every!r} is invalid with holdout: a positive divisor of "
            f"updates={updates!r} (the held-out error is measured every eval_every steps)"
        )
    demos = jax.tree.map(jnp.asarray, demos)
    n = demos.obs.shape[1]
    tx = optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.adam(lr))
    chunk = eval_every if holdout is not None else updates

    @jax.jit
    def run(params, opt, demos, key):
        def step(c, k):
            params, opt = c
            cols = jax.random.choice(k, n, (batch,), replace=n < batch)
            d = demos.episodes(cols)
            value, grads = jax.value_and_grad(lambda p: error(policy, p, d, loss))(params)
            upd, opt = tx.update(grads, opt, params)
            return (optax.apply_updates(params, upd), opt), value

        return jax.lax.scan(step, (params, opt), jax.random.split(key, chunk))

    # The held-out episodes are an argument, not a constant folded into the program.
    held_error = jax.jit(lambda p, d: error(policy, p, d, loss))
    holdout = None if holdout is None else jax.tree.map(jnp.asarray, holdout)
    opt, losses, held = tx.init(params), [], []
    best = params
    if holdout is not None:
        held.append((0, float(held_error(params, holdout))))
    for done in range(0, updates, chunk):
        key, k = jax.random.split(key)
        (params, opt), loss = run(params, opt, demos, k)
        losses.append(np.asarray(loss))
        if holdout is not None:
            held.append((done + chunk, float(held_error(params, holdout))))
            if held[-1][1] <= min(e for _, e in held):
                best = params
    return (best if holdout is not None else params), np.concatenate(losses)[:updates], held
