"""A2C: the synchronous advantage actor-critic, run by the PPO code with ``loss="a2c"``.

It shares the rollout, the truncation-correct GAE and the update with PPO; what differs is
one epoch over one minibatch, the vanilla policy-gradient loss -A log pi (no ratio, no
clipping, no value clipping) and a short rollout, as in Mnih et al. (2016) and SB3's A2C.
"""

from __future__ import annotations

from usv_jax.agents.ppo import PPOConfig, make_algorithm  # noqa: F401  (re-exported)


def a2c_config(**overrides) -> PPOConfig:
    """A2C defaults (``PPOConfig`` with loss="a2c"); keyword arguments override them."""
    defaults = dict(loss="a2c", epochs=1, minibatches=1, rollout_len=8, lr=7e-4, gae_lambda=1.0,
                    clip_value=False, normalize_advantage=False, anneal_lr=False, network="mlp")
    defaults.update(overrides)
    return PPOConfig(**defaults)
