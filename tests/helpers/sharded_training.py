"""Run by tests/test_sharding.py in a fresh process with 2 forced CPU devices: train the
same tiny PPO unsharded, sharded by seed and sharded by boat, and compare the parameters."""

import os
import sys

os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"

import jax  # noqa: E402
import numpy as np  # noqa: E402

from usv_jax.agents.ppo import PPOConfig  # noqa: E402
from usv_jax.runner import train  # noqa: E402
from usv_jax.training import config as C  # noqa: E402
from usv_jax.training.runs import load_run  # noqa: E402


def tiny(seeds, shard):
    agent = PPOConfig(
        network="mlp", num_boats=8, rollout_len=8, epochs=1, minibatches=2, hidden=(16,), total_steps=8 * 8 * 4
    )
    env = C.EnvConfig(
        scenario="two_goals", n_rays=8, pool_size=8, params={"max_steps": 40}
    )  # no held-out suite: no eval
    return C.TrainConfig(algo="ppo", env=env, agent=agent, seeds=seeds, log_every=2, shard=shard)


def main(out):
    assert jax.device_count() == 2, jax.devices()
    params = {}
    for name, cfg in (("one_device", tiny(2, False)), ("by_seed", tiny(2, True)), ("by_boat", tiny(1, True))):
        train(cfg, os.path.join(out, name), verbose=True, plots=False)
        params[name] = jax.tree.leaves(load_run(os.path.join(out, name))[2].params)
    for a, b in zip(params["one_device"], params["by_seed"]):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
    for a, b in zip(params["one_device"], params["by_boat"]):  # seed 0 alone == seed 0 of the pair
        np.testing.assert_allclose(np.asarray(a)[0], np.asarray(b)[0], rtol=1e-4, atol=1e-5)
    print("SHARDED-OK")


if __name__ == "__main__":
    main(sys.argv[1])
