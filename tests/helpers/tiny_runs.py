"""Tiny run configs shared by the fault-injection tests and their helper process."""

from usv_jax.training import config as C


def fault_config():
    """LSTM-PPO with RND on open water: 8 chunks of 1 update, a checkpoint and a held-out
    evaluation after every other chunk, so kills land before, during and after writes."""
    agent = C.registry.agent_config(
        "lstm_ppo",
        num_boats=8,
        rollout_len=8,
        epochs=1,
        minibatches=2,
        hidden=(16,),
        lstm_size=16,
        embed=8,
        total_steps=8 * 8 * 8,
    )
    env = C.EnvConfig(scenario="open_water", n_rays=8, pool_size=8, params={"max_steps": 20})
    return C.TrainConfig(
        algo="lstm_ppo", env=env, agent=agent, seeds=2, log_every=1, eval_every=2, eval_episodes=4, checkpoint_every=1
    )
