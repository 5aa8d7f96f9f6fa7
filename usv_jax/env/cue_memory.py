"""A diagnostic memory task on the USVEnv batch API (bsuite's ``memory_length``, made
continuous): a cue is shown at the first step only, and after ``delay`` blank steps the
agent is asked for it.

Observation (3 floats): ``[cue, t / delay, query]``, where ``cue`` is +1 or -1 at t = 0
and 0 afterwards, and ``query`` is 1 at t = ``delay`` only.  The action is one float in
[-1, 1]; the one answered at the query step ends the episode with reward +1 (and
``success``) when its sign matches the cue, -1 otherwise; every other step pays 0.

At the query step a feed-forward policy sees the same observation whatever the cue was,
so it cannot beat 50% success; a frame stack shorter than ``delay + 1`` cannot either; a
recurrent policy can reach 100%.  It trains with the same trainers as :class:`USVEnv`
(``ppo.make_algorithm(cfg, CueMemoryEnv(8), None)``): it is how the tests show that the
LSTM's carry, its resets inside the scan and its sequence minibatches really carry memory.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from usv_jax import _validation as V
from usv_jax.env.batch import BatchAPI


@struct.dataclass
class CueMemoryState:
    cue: jax.Array  # [] +1 or -1
    step: jax.Array  # [] int32
    episode_return: jax.Array  # []


class CueMemoryEnv(BatchAPI):
    """The cue-recall task with ``delay`` blank steps between the cue and the query."""

    observation_size = 3
    action_size = 1
    default_params = None  # nothing numeric to vary; kept for the USVEnv call signature

    def __init__(self, delay: int = 8):
        self.delay = delay
        V.integers("CueMemoryEnv", self, ("delay",))

    def _observe(self, cue, t):
        return jnp.stack([jnp.where(t == 0, cue, 0.0), t / self.delay, (t == self.delay).astype(jnp.float32)])

    def reset(self, key, params=None):
        cue = jnp.where(jax.random.bernoulli(key), 1.0, -1.0)
        state = CueMemoryState(cue, jnp.int32(0), jnp.float32(0.0))
        return self._observe(cue, state.step), state

    def step(self, key, state: CueMemoryState, action, params=None):
        """Returns (obs, state, reward, terminated, truncated, info), auto-resetting."""
        answered = state.step == self.delay
        correct = jnp.sign(action[0]) == state.cue
        reward = jnp.where(answered, jnp.where(correct, 1.0, -1.0), 0.0)
        t = state.step + 1
        episode_return = state.episode_return + reward
        reset_obs, reset_state = self.reset(key)
        next_state = jax.tree.map(
            lambda r, s: jnp.where(answered, r, s), reset_state, CueMemoryState(state.cue, t, episode_return)
        )
        final_obs = self._observe(state.cue, t)
        false = jnp.zeros((), bool)
        info = {
            "success": answered & correct,
            "collision": false,
            "done": answered,
            "final_obs": final_obs,
            "episode_return": episode_return,
            "episode_length": t,
            "path_length": jnp.float32(0.0),
        }
        return jnp.where(answered, reset_obs, final_obs), next_state, reward, answered, false, info
