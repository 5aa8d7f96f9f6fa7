"""Standard free-running manoeuvres: turning circle and zig-zag (ITTC definitions).

Both start from straight running at ``params.design_speed`` with the propeller at the
self-propulsion point (solved with :func:`self_propulsion_rps`, not hard-coded) and move the
rudder at the vessel's rudder rate; the propeller speed is then held constant.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from usv_jax.dynamics import mmg
from usv_jax.dynamics.actuators import rate_limited
from usv_jax.dynamics.disturbances import Disturbance
from usv_jax.dynamics.integrate import derivatives, rk4


def self_propulsion_rps(p: mmg.MMGParams, speed=None, iterations: int = 80):
    """Propeller speed [rev/s] at which the surge force is zero in straight running at
    ``speed`` (default ``p.design_speed``), found by bisection on the full force model."""
    U = p.design_speed if speed is None else speed

    def surge(n):
        return mmg.total_forces(jnp.asarray(U, jnp.float32), 0.0, 0.0, n, 0.0, p)[0]

    def body(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        pos = surge(mid) > 0.0
        return jnp.where(pos, lo, mid), jnp.where(pos, mid, hi)

    lo, hi = jax.lax.fori_loop(0, iterations, body, (jnp.float32(0.0), jnp.float32(4.0 * p.n_max)))
    return 0.5 * (lo + hi)


def _simulate(p: mmg.MMGParams, rudder_rule, duration_s: float, dt: float):
    """Integrate from straight running; ``rudder_rule(psi, target) -> target`` picks the
    rudder order each step.  Returns numpy arrays t, x, y, psi, u, v, r, delta."""
    n = self_propulsion_rps(p)
    dist = Disturbance()
    steps = int(round(duration_s / dt))

    def step(carry, _):
        y, delta, target = carry
        target = rudder_rule(y[2], target)
        delta = rate_limited(delta, target, p.delta_rate, dt)
        y = rk4(lambda z: derivatives(z, n, delta, p, dist), y, dt)
        return (y, delta, target), jnp.concatenate([y, delta[None]])

    y0 = jnp.array([0.0, 0.0, 0.0, p.design_speed, 0.0, 0.0], jnp.float32)
    init = (y0, jnp.float32(0.0), jnp.float32(0.0))
    _, traj = jax.jit(lambda c: jax.lax.scan(step, c, None, length=steps))(init)
    traj = np.asarray(traj, np.float64)
    t = dt * np.arange(1, steps + 1)
    out = {k: traj[:, i] for i, k in enumerate(["x", "y", "psi", "u", "v", "r", "delta"])}
    out["t"] = t
    out["n_rps"] = float(n)
    return out


def _crossing(values, level, target):
    """Linear interpolation of ``target`` where ``values`` first reaches ``level``."""
    idx = np.nonzero(values >= level)[0]
    if len(idx) == 0:
        return float("nan")
    i = idx[0]
    if i == 0:
        return float(target[0])
    f = (level - values[i - 1]) / (values[i] - values[i - 1])
    return float(target[i - 1] + f * (target[i] - target[i - 1]))


def turning_circle(
    p: mmg.MMGParams, rudder_deg: float = 35.0, duration_s: float | None = None, dt: float = 0.05
) -> dict:
    """Turning test with the rudder ordered to ``rudder_deg`` (positive: starboard).

    Returns advance and transfer at 90 deg heading change, tactical diameter (transfer at
    180 deg), all also divided by L, the steady speed ratio, and the trajectory.
    """
    if not (0.0 < abs(rudder_deg) <= 90.0):
        raise ValueError(f"rudder_deg={rudder_deg!r} is invalid: must satisfy 0 < |rudder_deg| <= 90")
    target = np.deg2rad(rudder_deg)
    duration = duration_s if duration_s is not None else 60.0 * float(p.L) / float(p.design_speed)
    tr = _simulate(p, lambda psi, _: jnp.float32(target), duration, dt)
    sign = np.sign(rudder_deg)
    heading = sign * tr["psi"]
    advance = _crossing(heading, np.pi / 2, tr["x"])
    transfer = float(sign * _crossing(heading, np.pi / 2, tr["y"]))
    tactical = float(sign * _crossing(heading, np.pi, tr["y"]))
    L = float(p.L)
    U = np.hypot(tr["u"], tr["v"])
    return {
        "advance_m": advance,
        "transfer_m": transfer,
        "tactical_diameter_m": tactical,
        "advance_over_L": advance / L,
        "transfer_over_L": transfer / L,
        "tactical_diameter_over_L": tactical / L,
        "steady_speed_ratio": float(U[-1] / float(p.design_speed)),
        "self_propulsion_rps": tr["n_rps"],
        "trajectory": tr,
    }


def zigzag(
    p: mmg.MMGParams,
    angle_deg: float = 20.0,
    heading_deg: float | None = None,
    duration_s: float | None = None,
    dt: float = 0.05,
) -> dict:
    """Zig-zag test ``angle_deg``/``heading_deg`` (default equal), starboard first.

    Returns the first and second overshoot angles [deg] and the trajectory.
    """
    if not (0.0 < angle_deg <= 90.0):
        raise ValueError(f"angle_deg={angle_deg!r} is invalid: must lie in (0, 90]")
    check = np.deg2rad(angle_deg if heading_deg is None else heading_deg)
    rud = np.deg2rad(angle_deg)

    def rule(psi, target):
        start = target == 0.0
        flip_to_port = (target > 0) & (psi >= check)
        flip_to_stbd = (target < 0) & (psi <= -check)
        new = jnp.where(flip_to_port, -rud, jnp.where(flip_to_stbd, rud, target))
        return jnp.where(start, jnp.float32(rud), new).astype(jnp.float32)

    duration = duration_s if duration_s is not None else 40.0 * float(p.L) / float(p.design_speed)
    tr = _simulate(p, rule, duration, dt)
    psi = np.rad2deg(tr["psi"])
    d = tr["delta"]
    # Times where the rudder order changes sign: detected from the rudder moving through zero.
    reversals = np.nonzero(np.diff(np.sign(np.round(d, 6))) != 0)[0]
    # The first sign change is from 0 to +; the reversals proper follow.
    first = np.nonzero(psi >= np.rad2deg(check))[0]
    if len(first) == 0:
        raise RuntimeError("zig-zag: heading never reached the check angle; lengthen duration_s")
    i1 = first[0]
    second = np.nonzero(psi[i1:] <= -np.rad2deg(check))[0]
    i2 = i1 + second[0] if len(second) else len(psi) - 1
    third = np.nonzero(psi[i2:] >= np.rad2deg(check))[0]
    i3 = i2 + third[0] if len(third) else len(psi) - 1
    first_overshoot = float(psi[i1 : i2 + 1].max() - np.rad2deg(check))
    second_overshoot = float(-np.rad2deg(check) - psi[i2 : i3 + 1].min())
    return {
        "first_overshoot_deg": first_overshoot,
        "second_overshoot_deg": second_overshoot,
        "rudder_reversals": int(len(reversals)),
        "self_propulsion_rps": tr["n_rps"],
        "trajectory": tr,
    }
