"""Agents: PPO and LSTM-PPO, A2C, SAC (one file each), their shared networks, rollout and
curiosity, the name registry, and a scripted baseline."""
