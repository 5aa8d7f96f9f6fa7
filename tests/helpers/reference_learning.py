"""Parameters of every preset after a fixed number of updates on a tiny setup.

``python tests/helpers/reference_learning.py`` records them in
``tests/data/reference_params.npz``; ``tests/test_reference_learning.py`` recomputes them
and compares.  They were first recorded before the agents were split into one file per
algorithm (issue 13), so the test pins that the refactor left learning unchanged; a change
that is meant to alter learning re-records them and says so in its commit (``sac`` and
``a2c`` were re-recorded for issue 12's recipes: n-step LayerNorm SAC, RMSprop A2C).
"""

import os
import sys

import jax
import numpy as np

import usv_jax  # noqa: F401  (sets the XLA flag before the backend starts)
from usv_jax.training import config as C

PATH = os.path.join(os.path.dirname(__file__), "..", "data", "reference_params.npz")
UPDATES = 3
# Small enough to run in seconds, large enough that every code path runs: RND on for
# lstm_ppo, several minibatches and epochs, SAC past its warm-up with gradient steps.
SETTINGS = {
    "lstm_ppo": [
        "agent.num_boats=8",
        "agent.rollout_len=8",
        "agent.hidden=[16,16]",
        "agent.lstm_size=16",
        "agent.embed=8",
    ],
    "ppo": ["agent.num_boats=8", "agent.rollout_len=8", "agent.hidden=[16,16]"],
    "a2c": ["agent.num_boats=8", "agent.hidden=[16,16]"],
    "sac": [
        "agent.num_boats=8",
        "agent.rollout_len=4",
        "agent.grad_steps=2",
        "agent.hidden=[16,16]",
        "agent.learning_starts=32",
        "agent.batch_size=32",
        "agent.buffer_size=512",
    ],
}
ENV = ['env.scenario="paper_simple"', "env.pool_size=4", "env.n_rays=16"]


def config(algo: str):
    cfg = C.apply_overrides(C.preset(algo), ENV + SETTINGS[algo])
    spu = cfg.agent.num_boats * cfg.agent.rollout_len
    return C.apply_overrides(cfg, [f"agent.total_steps={spu * UPDATES}"])


def flat_params(algo: str) -> dict:
    cfg = config(algo)
    env, env_params = cfg.env.make()
    algo_fns = C.make_algorithm(cfg, env, env_params)
    state = jax.jit(algo_fns.init)(jax.random.key(0))
    update = jax.jit(algo_fns.update)
    for _ in range(UPDATES):
        state, _ = update(state)
    leaves = jax.tree.leaves(algo_fns.params_of(state))
    return {f"{algo}/{i}": np.asarray(x) for i, x in enumerate(leaves)}


if __name__ == "__main__":
    # Naming some algorithms re-records only theirs and keeps the others' arrays.
    names = sys.argv[1:] or list(SETTINGS)
    kept = {}
    if os.path.exists(PATH):
        with np.load(PATH) as old:
            kept = {k: old[k] for k in old.files if k.split("/")[0] not in names}
    out = dict(kept)
    for algo in names:
        out.update(flat_params(algo))
    np.savez(PATH, **out)
    print(f"wrote {len(out)} arrays to {PATH}")
