"""Environmental disturbances: uniform current, wind and mean wave drift.

All are parameters (pytree leaves), so each boat of a batch can get its own.
Conventions: world frame x north, y east; ``current_*`` and ``wind_*`` are the velocity
the water or the air moves *towards* [m/s]; ``wave_direction`` is the direction the waves
travel towards [rad, from +x towards +y].
"""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct

from usv_jax import _validation as V
from usv_jax.dynamics.mmg import MMGParams

_OWNER = "Disturbance"
GRAVITY = 9.81


@struct.dataclass
class Disturbance:
    current_x: float = 0.0  # [m/s]
    current_y: float = 0.0  # [m/s]
    wind_x: float = 0.0  # [m/s]
    wind_y: float = 0.0  # [m/s]
    wave_amplitude: float = 0.0  # regular-wave amplitude [m]
    wave_direction: float = 0.0  # [rad]
    rho_air: float = 1.225  # [kg/m^3]

    def __post_init__(self):
        V.all_finite_fields(self, _OWNER)
        V.non_negative(_OWNER, "wave_amplitude", self.wave_amplitude)
        V.positive(_OWNER, "rho_air", self.rho_air)


def world_to_body(psi, x, y):
    c, s = jnp.cos(psi), jnp.sin(psi)
    return c * x + s * y, -s * x + c * y


def body_to_world(psi, x, y):
    c, s = jnp.cos(psi), jnp.sin(psi)
    return c * x - s * y, s * x + c * y


def wind_force(psi, u, v, p: MMGParams, dist: Disturbance):
    """Wind (X, Y, N) on the hull above water, from the apparent wind.

    ``(u, v)`` is the water-relative velocity; the current is added to get the velocity
    over ground, which is what the air sees.  Coefficient curves (Isherwood-like, as used
    by mmgdynamics): C_X = -0.9 cos g, C_Y = -0.95 sin g, C_N = -0.2 sin 2g, with g the
    angle the apparent wind comes *from*, measured from the bow towards starboard.
    """
    cu, cv = world_to_body(psi, dist.current_x, dist.current_y)
    wu, wv = world_to_body(psi, dist.wind_x, dist.wind_y)
    ax = wu - (u + cu)
    ay = wv - (v + cv)
    Va2 = ax * ax + ay * ay
    gamma = jnp.arctan2(-ay, -ax)
    q = 0.5 * dist.rho_air * Va2
    X = q * p.A_F * (-0.9 * jnp.cos(gamma))
    Y = q * p.A_L * (-0.95 * jnp.sin(gamma))
    N = q * p.A_L * p.L * (-0.2 * jnp.sin(2.0 * gamma))
    return X, Y, N


def wave_drift_force(psi, p: MMGParams, dist: Disturbance):
    """Mean second-order wave drift (X, Y, N) = 0.5 rho g L a^2 (C_X cos x, C_Y sin x, C_N sin 2x),
    x the wave travel direction relative to the heading.  The coefficients are
    order-of-magnitude values (per vessel, in ``MMGParams``), not a fitted drift model.
    """
    chi = dist.wave_direction - psi
    q = 0.5 * p.rho * GRAVITY * p.L * dist.wave_amplitude**2
    return (q * p.wave_C_X * jnp.cos(chi), q * p.wave_C_Y * jnp.sin(chi), q * p.L * p.wave_C_N * jnp.sin(2.0 * chi))


def environmental_force(psi, u, v, p: MMGParams, dist: Disturbance):
    """Wind plus wave drift (X, Y, N) in the body frame."""
    Xw, Yw, Nw = wind_force(psi, u, v, p, dist)
    Xd, Yd, Nd = wave_drift_force(psi, p, dist)
    return Xw + Xd, Yw + Yd, Nw + Nd
