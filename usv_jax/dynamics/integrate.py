"""Fixed-step integration of the vessel: actuators (rate limits) then classical RK4.

Within one sub-step the propeller speed and rudder angle are held (zero-order hold); they
are advanced by their rate limits at the start of each sub-step.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from usv_jax.dynamics import mmg
from usv_jax.dynamics.actuators import actuator_step
from usv_jax.dynamics.disturbances import Disturbance, body_to_world, environmental_force


@struct.dataclass
class VesselState:
    """Pose and water-relative velocities of one vessel (midship reference point).

    x, y [m] (north, east), psi [rad], u, v [m/s] through the water, r [rad/s],
    n [rev/s] propeller speed, delta [rad] rudder angle.
    """

    x: jax.Array
    y: jax.Array
    psi: jax.Array
    u: jax.Array
    v: jax.Array
    r: jax.Array
    n: jax.Array
    delta: jax.Array

    @classmethod
    def create(cls, x=0.0, y=0.0, psi=0.0, u=0.0, v=0.0, r=0.0, n=0.0, delta=0.0):
        f = lambda a: jnp.asarray(a, jnp.float32)
        return cls(f(x), f(y), f(psi), f(u), f(v), f(r), f(n), f(delta))

    def ground_velocity(self, dist: Disturbance):
        """World-frame velocity over ground (vx, vy) [m/s]."""
        vx, vy = body_to_world(self.psi, self.u, self.v)
        return vx + dist.current_x, vy + dist.current_y


def derivatives(y, n, delta, p: mmg.MMGParams, dist: Disturbance):
    """Time derivative of y = [x, y, psi, u, v, r] with n and delta held."""
    _, _, psi, u, v, r = y
    ext = environmental_force(psi, u, v, p, dist)
    du, dv, dr = mmg.accelerations(u, v, r, n, delta, p, ext)
    vx, vy = body_to_world(psi, u, v)
    return jnp.stack([vx + dist.current_x, vy + dist.current_y, r, du, dv, dr])


def rk4(f, y, dt):
    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    return y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def vessel_step(state: VesselState, command, p: mmg.MMGParams, dist: Disturbance, dt, substeps: int = 1) -> VesselState:
    """Advance ``state`` by ``dt`` seconds under the normalised ``command`` in [-1, 1]^2.

    ``substeps`` (static) RK4 steps of ``dt / substeps`` each.
    """
    h = dt / substeps

    def one(carry, _):
        y, n, delta = carry
        n, delta = actuator_step(n, delta, command, p, h)
        y = rk4(lambda z: derivatives(z, n, delta, p, dist), y, h)
        return (y, n, delta), None

    y0 = jnp.stack([state.x, state.y, state.psi, state.u, state.v, state.r])
    (y, n, delta), _ = jax.lax.scan(one, (y0, state.n, state.delta), None, length=substeps)
    return VesselState(y[0], y[1], y[2], y[3], y[4], y[5], n, delta)
