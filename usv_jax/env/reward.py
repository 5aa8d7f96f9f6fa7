"""The paper's multi-term reward, each term returned on its own.

R = sum_k w_k R_k with, per step:
- ``end``: 1 on reaching the goal (within ``success_radius``);
- ``distance``: progress towards the goal d_{t-1} - d_t [m] (potential-based, the
  default); with ``distance_mode="inverse"`` the literal reading 1 / max(d_t, 1 m);
- ``proximity``: -(1 - c / proximity_range)^2 while the hull clearance c to the nearest
  obstacle is below ``proximity_range`` (35 m in the paper), 0 beyond;
- ``collision``: -1 on hull contact or on leaving the area (both end the episode);
- ``direction``: cos of the angle between heading and the bearing to the goal;
- ``drift``: -1 when |v| > |u| (sway exceeds surge);
- ``time``: -1 per step;
- ``colreg_port`` (scenarios with target vessels; weight 0 by default): while some target
  is a head-on or give-way encounter, minus how far own ship is to port of her heading at
  the encounter's entry, in units of 15 deg and clipped at 1 (Rules 14-16 ask for a
  starboard alteration and no swing to port);
- ``colreg_stand_on`` (same): while some target is a stand-on or overtaken encounter
  still beyond the extremis range, minus how far own ship's heading or speed has left its
  value at entry, in units of the tolerances (5 deg, 20%), the larger of the two, clipped
  at ``stand_on_cap`` (Rule 17(a): keep course and speed until the give-way vessel's
  inaction forces own ship to act).  With the default cap of 1 every drift past 5 deg
  costs the same, so the only saving left is a shorter encounter, which a hard turn away
  buys; a larger cap keeps a larger drift dearer than a small one;
- ``colreg_extremis`` (same): once a stand-on target is within the extremis range,
  the ``colreg_port`` measure (Rule 17(c): the action she must now take is not a turn to
  port for a vessel on her port side; ``colreg_stand_on`` stops counting there);
- ``colreg_cpa`` (same): minus the sum over targets at risk (0 < TCPA <= 60 s, range
  < 120 m) of exp(-DCPA / ``cpa_distance``), a safe-distance term on the predicted closest
  approach (a target own ship stands on for counts only within the extremis range);
- ``colreg_verdict`` (same): at the step each encounter ends (its target past, or the
  episode over), +1 if own ship kept every rule the compliance checks judge through it
  (the manoeuvre its type asks for and the safe distance), -1 if she broke one: the
  compliance metric as a reward, where the other terms shape the way to it.
The COLREG terms are computed by :func:`usv_jax.world.colreg.reward_terms` with the
thresholds the compliance checks use.
Weights are pytree leaves, so they can be swept or scheduled (the paper's staged
schedule: a high collision weight early, a higher path weight later).
"""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct

from usv_jax import _validation as V

TERMS = (
    "end",
    "distance",
    "proximity",
    "collision",
    "direction",
    "drift",
    "time",
    "colreg_port",
    "colreg_stand_on",
    "colreg_extremis",
    "colreg_cpa",
    "colreg_verdict",
)
COLREG_TERMS = ("colreg_port", "colreg_stand_on", "colreg_extremis", "colreg_cpa", "colreg_verdict")
_OWNER = "RewardParams"


@struct.dataclass
class RewardParams:
    end: float = 100.0
    distance: float = 1.0
    proximity: float = 0.5
    collision: float = 100.0
    direction: float = 0.05
    drift: float = 0.1
    time: float = 0.05
    colreg_port: float = 0.0
    colreg_stand_on: float = 0.0
    colreg_extremis: float = 0.0
    colreg_cpa: float = 0.0
    colreg_verdict: float = 0.0
    proximity_range: float = 35.0  # [m]
    cpa_distance: float = 10.0  # DCPA scale of the colreg_cpa term [m]
    stand_on_cap: float = 1.0  # where colreg_stand_on saturates, in units of its tolerances
    distance_mode: str = struct.field(pytree_node=False, default="progress")

    def __post_init__(self):
        for name in TERMS:
            V.finite(_OWNER, name, getattr(self, name))
        V.positive(_OWNER, "proximity_range", self.proximity_range)
        V.positive(_OWNER, "cpa_distance", self.cpa_distance)
        V.positive(_OWNER, "stand_on_cap", self.stand_on_cap)
        if self.distance_mode not in ("progress", "inverse"):
            raise ValueError(
                f"{_OWNER}.distance_mode={self.distance_mode!r} is invalid: choose 'progress' or 'inverse'"
            )


def reward_terms(
    prev_goal_distance, goal_distance, clearance, heading_error, u, v, success, failure, params: RewardParams
) -> dict:
    """Unweighted terms (see module docstring); all scalars."""
    if params.distance_mode == "progress":
        distance = prev_goal_distance - goal_distance
    else:
        distance = 1.0 / jnp.maximum(goal_distance, 1.0)
    closeness = jnp.clip(1.0 - jnp.maximum(clearance, 0.0) / params.proximity_range, 0.0, 1.0)
    zero = jnp.zeros_like(goal_distance)
    return {
        **{k: zero for k in COLREG_TERMS},  # set by the env where there are target vessels
        "end": success.astype(jnp.float32),
        "distance": distance,
        "proximity": -(closeness**2),
        "collision": -failure.astype(jnp.float32),
        "direction": jnp.cos(heading_error),
        "drift": -(jnp.abs(v) > jnp.abs(u)).astype(jnp.float32),
        "time": -jnp.ones_like(goal_distance),
    }


def total_reward(terms: dict, params: RewardParams):
    return sum(getattr(params, k) * terms[k] for k in TERMS)
