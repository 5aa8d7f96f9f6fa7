"""Ship dynamics: the MMG 3-DOF model, actuators, disturbances, integration, presets."""

from usv_jax.dynamics import actuators, disturbances, integrate, maneuvers, mmg, presets
from usv_jax.dynamics.disturbances import Disturbance
from usv_jax.dynamics.integrate import VesselState, vessel_step
from usv_jax.dynamics.mmg import MMGParams

__all__ = [
    "actuators",
    "disturbances",
    "integrate",
    "maneuvers",
    "mmg",
    "presets",
    "Disturbance",
    "VesselState",
    "vessel_step",
    "MMGParams",
]
