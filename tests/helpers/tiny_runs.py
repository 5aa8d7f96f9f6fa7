"""Tiny LSTM-PPO run configs shared by the training and fault-injection tests (and the
fault-injection helper process, which must build exactly the reference's config)."""

from usv_jax.training import config as C


def tiny_lstm_config(updates: int, max_steps: int, agent_changes=None, **changes):
    """LSTM-PPO (RND on) on open water, 8 boats x 8 steps per update, 2 seeds."""
    agent = C.registry.agent_config(
        "lstm_ppo",
        num_boats=8,
        rollout_len=8,
        epochs=1,
        minibatches=2,
        hidden=(16,),
        lstm_size=16,
        embed=8,
        total_steps=8 * 8 * updates,
        **(agent_changes or {}),
    )
    env = C.EnvConfig(scenario="open_water", n_rays=8, pool_size=8, params={"max_steps": max_steps})
    base = dict(algo="lstm_ppo", env=env, agent=agent, seeds=2, eval_episodes=4, checkpoint_every=1)
    return C.TrainConfig(**{**base, **changes})


def fault_config():
    """8 chunks of 1 update, a held-out evaluation every other chunk and a checkpoint after
    every chunk, so kills land before, during and after writes."""
    return tiny_lstm_config(8, 20, log_every=1, eval_every=2)


def multihost_config(updates: int = 4):
    """Two seeds over two processes (one device each: laid out by seed), an evaluation
    every other chunk and a checkpoint every chunk."""
    return tiny_lstm_config(updates, 20, log_every=1, eval_every=2, shard=True)
