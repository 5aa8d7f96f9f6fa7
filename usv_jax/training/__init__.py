"""Composing agents with envs: configs, the chunked host loop and its callbacks, run
directories, checkpoints and device placement."""
