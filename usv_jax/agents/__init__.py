"""Agents: scripted baselines (and, later, the learning algorithms)."""
