"""Start PPO from given policy parameters (fine-tuning), and imitate that start.

Behaviour cloning (:mod:`usv_jax.training.imitation`) fits a policy to a teacher's actions
but cannot learn what the teacher never shows (its students drift off the teacher's states
and pass unsafe); reinforcement learning from a random start finds safety but not the
teacher's manners.  The usual remedy (kickstarting and "BC then RL" in the imitation
literature; AlphaStar's KL to its supervised policy) starts RL from the cloned policy and
keeps it near that start while the return improves.  Here:

- :func:`save` writes a policy's parameters (``flax.serialization``'s msgpack; the file
  knows nothing of the network, so it is read against the network of the run that loads
  it, and a mismatch is an error naming both);
- ``PPOConfig.init_policy=FILE`` starts every seed's policy from that file (actor and
  critic; the critic of a cloned policy was never trained, so its values start as noise
  that the first updates fit) with the exploration noise of ``PPOConfig.log_std_init``,
  since imitation fits the mode only and says nothing of how widely to explore;
- ``PPOConfig.teacher=init_policy`` adds the kickstarting loss towards that starting
  policy, frozen (:class:`StartPolicyTeacher`: its deterministic action on the student's
  own observations, through its own recurrent state), with the weight ``teacher_coef``
  annealed by ``teacher_anneal`` like every teacher.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization, traverse_util

from usv_jax.agents.networks import Policy

_FIELD = "PPOConfig.init_policy"


def save(path: str, params) -> None:
    """Write ``params`` (one policy's, no seed axis) to ``path``, atomically."""
    blob = serialization.to_bytes(jax.tree.map(np.asarray, params))
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(blob)
    os.replace(tmp, path)


def load(path: str, template, log_std: float | None = None, field: str = _FIELD):
    """The parameters in ``path``, checked leaf by leaf against ``template`` (a freshly
    initialised policy of the network that will use them); with ``log_std``, the
    exploration noise's log-std leaf (``log_std``) set to that value.  ``field``: what
    errors name the file as."""
    try:
        with open(path, "rb") as f:
            raw = serialization.msgpack_restore(f.read())
    except OSError as e:
        raise ValueError(f"{field}={path!r} cannot be read: {e.strerror}") from None
    except Exception as e:  # not msgpack at all
        raise ValueError(f"{field}={path!r} is not a policy file written by start_policy.save ({e})") from None
    flat_want = traverse_util.flatten_dict(serialization.to_state_dict(template), sep="/")
    flat_got = traverse_util.flatten_dict(raw, sep="/")
    if set(flat_want) != set(flat_got):
        missing, extra = sorted(set(flat_want) - set(flat_got)), sorted(set(flat_got) - set(flat_want))
        raise ValueError(
            f"{field}={path!r} does not fit this run's network: missing {missing[:3]}, unexpected {extra[:3]} "
            "(the file must come from the same network, sizes and observation)"
        )
    for name, leaf in flat_want.items():
        got = np.shape(flat_got[name])
        if got != np.shape(leaf):
            raise ValueError(
                f"{field}={path!r} does not fit this run's network: {name} has shape {got}, "
                f"this network's is {np.shape(leaf)} (the file must come from the same network, sizes and observation)"
            )
    params = serialization.from_state_dict(template, raw)
    params = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), params)
    if log_std is not None:
        params = _set_log_std(params, log_std)
    return params


def _set_log_std(params, value: float):
    """``params`` with every leaf named ``log_std`` (the policy head's noise) filled with ``value``."""

    def fill(path, x):
        return jnp.full_like(x, value) if getattr(path[-1], "key", None) == "log_std" else x

    return jax.tree_util.tree_map_with_path(fill, params)


class StartPolicyTeacher:
    """A frozen policy as a kickstarting teacher: the teacher contract of
    :mod:`usv_jax.agents.rollout` (``init_carry``, ``act``), acting by the deterministic
    action of ``policy`` with ``params`` on the student's observations."""

    def __init__(self, policy: Policy, params):
        self.policy = policy
        self.params = params

    def init_carry(self, n: int):
        return self.policy.initial_carry(n)

    def act(self, params, carry, obs, reset, env_state=None):
        del params, env_state  # the frozen parameters are its own
        carry, pi, _ = self.policy.step(self.params, carry, obs, reset)
        return carry, pi.mode()
