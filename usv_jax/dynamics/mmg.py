"""MMG standard 3-DOF manoeuvring model (Yasukawa & Yoshimura 2015, J Mar Sci Technol 20:37-52).

Axes: body axes at midship, x forward, y starboard, z down.  ``v`` is the sway velocity at
midship and ``x_G`` the longitudinal position of the centre of gravity from midship, so the
equations are the ones of the paper's Eq. (4), with hull forces from its polynomials,
propeller thrust from a quadratic K_T(J) and the rudder normal force with effective inflow.

Velocities ``(u, v, r)`` handed to these functions are *relative to the water*.  A uniform
steady current is a Galilean change of frame, so the hydrodynamics need nothing else; the
current enters the position kinematics (see ``integrate.py``).

Singular points of the textbook form, and how they are removed:
- ``v' = v/U`` and ``r' = r L/U`` for U -> 0: the hull polynomials use
  ``U_h = sqrt(u^2 + v^2 + U_floor^2)`` and are blended, below ``U_blend``, into a strip-theory
  cross-flow drag model that is valid when the ship barely moves or goes astern;
- ``8 K_T / (pi J^2)`` for J -> 0 (bollard pull): the rudder inflow uses the equivalent
  actuator-disc slipstream ``sqrt(u_P^2 + 8 T / (rho pi D^2))``, identical for J > 0 and
  finite at J = 0;
- thrust is written as ``rho D^4 (k0 n|n| + k1 |n| u_P / D + k2 u_P |u_P| / D^2)``, which is the
  MMG ``rho n^2 D^4 K_T(J)`` whenever n > 0 and u_P >= 0, and a documented quadrant extension
  (astern thrust) otherwise; it needs no division by n.
"""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct

from usv_jax import _validation as V

_OWNER = "MMGParams"


@struct.dataclass
class MMGParams:
    """Vessel description for the MMG model.  SI units; primed coefficients are the
    non-dimensional MMG ones (forces by 0.5 rho L d U^2, moments by 0.5 rho L^2 d U^2).

    Every field is a pytree leaf, so a batch of vessels (or of one vessel with randomised
    coefficients) is one ``vmap``.
    """

    # Geometry and mass
    rho: float = 1000.0  # water density [kg/m^3]
    L: float = 7.0  # length between perpendiculars [m]
    B: float = 1.27  # breadth [m]
    d: float = 0.46  # draught [m]
    displacement: float = 3.27  # displaced volume [m^3]
    x_G: float = 0.25  # CG position forward of midship [m]
    k_zz: float = 0.25  # yaw radius of gyration / L [-]
    m_x: float = 0.022  # added mass m_x' [-]
    m_y: float = 0.223  # added mass m_y' [-]
    J_z: float = 0.011  # added yaw inertia J_z' [-]
    # Hull polynomial coefficients
    R0: float = 0.022
    X_vv: float = -0.040
    X_vr: float = 0.002
    X_rr: float = 0.011
    X_vvvv: float = 0.771
    Y_v: float = -0.315
    Y_r: float = 0.083
    Y_vvv: float = -1.607
    Y_vvr: float = 0.379
    Y_vrr: float = -0.391
    Y_rrr: float = 0.008
    N_v: float = -0.137
    N_r: float = -0.049
    N_vvv: float = -0.030
    N_vvr: float = -0.294
    N_vrr: float = 0.055
    N_rrr: float = -0.013
    # Propeller
    D_P: float = 0.216  # propeller diameter [m]
    k0: float = 0.2931
    k1: float = -0.2753
    k2: float = -0.1385
    t_P: float = 0.220  # thrust deduction [-]
    w_P0: float = 0.40  # wake fraction straight ahead [-]
    x_P: float = -0.48  # propeller position x_P' [-]
    C1: float = 2.0
    C2_pos: float = 1.6  # C2 for beta_P > 0
    C2_neg: float = 1.1  # C2 for beta_P <= 0
    # Rudder
    H_R: float = 0.345  # rudder span [m]
    A_R: float = 0.0539  # rudder area [m^2]
    f_alpha: float = 2.747  # rudder lift gradient [1/rad]
    t_R: float = 0.387
    a_H: float = 0.312
    x_H: float = -0.464  # x_H' [-]
    x_R: float = -0.500  # x_R' [-]
    gamma_R_neg: float = 0.395  # flow straightening for beta_R < 0
    gamma_R_pos: float = 0.640  # flow straightening for beta_R >= 0
    l_R: float = -0.710  # l_R' [-]
    epsilon: float = 1.09
    kappa: float = 0.50
    # Actuators
    n_max: float = 20.0  # max ahead propeller speed [rev/s]
    n_min: float = -10.0  # max astern propeller speed [rev/s] (negative)
    n_rate: float = 10.0  # propeller acceleration limit [rev/s^2]
    delta_max: float = 0.6108652  # rudder limit [rad] (35 deg)
    delta_rate: float = 0.27366763  # rudder rate [rad/s] (15.68 deg/s, SIMMAN model rate)
    # Service condition and low-speed model
    design_speed: float = 1.179  # approach speed of the standard manoeuvres [m/s]
    U_floor: float = 0.02  # regularisation of U in v', r' [m/s]
    U_blend: float = 0.10  # below about this speed the cross-flow model takes over [m/s]
    C_D_lateral: float = 1.0  # cross-flow drag coefficient of the hull sections [-]
    # Windage and waves
    A_F: float = 0.57  # frontal windage area [m^2]
    A_L: float = 1.60  # lateral windage area [m^2]
    wave_C_X: float = 0.05  # mean wave-drift coefficients on 0.5 rho g L a^2 [-]
    wave_C_Y: float = 0.20
    wave_C_N: float = 0.02

    def __post_init__(self):
        V.all_finite_fields(self, _OWNER)
        for name in (
            "rho",
            "L",
            "B",
            "d",
            "displacement",
            "k_zz",
            "D_P",
            "H_R",
            "A_R",
            "n_max",
            "n_rate",
            "delta_max",
            "delta_rate",
            "design_speed",
            "U_floor",
            "U_blend",
        ):
            V.positive(_OWNER, name, getattr(self, name))
        V.in_range(_OWNER, "w_P0", self.w_P0, 0.0, 1.0, high_open=True)
        V.in_range(_OWNER, "n_min", self.n_min, -1e9, 0.0)
        V.in_range(_OWNER, "delta_max", self.delta_max, 0.0, 1.5707963, low_open=True)

    @property
    def mass(self):
        """Displacement mass [kg]."""
        return self.rho * self.displacement


def _cross_flow_drag(u, v, r, p: MMGParams):
    """Strip-theory sway force and yaw moment of the hull moving sideways or turning in place.

    Integrates -0.5 rho d C_D w|w| over the length, w(x) = v + x r, with Gauss-Legendre
    (5 points), so it is smooth and valid at any speed (used below ``U_blend``).
    """
    xi = jnp.array([-0.9061798459, -0.5384693101, 0.0, 0.5384693101, 0.9061798459])
    wi = jnp.array([0.2369268851, 0.4786286705, 0.5688888889, 0.4786286705, 0.2369268851])
    x = 0.5 * p.L * xi
    w = v + x * r
    q = -0.5 * p.rho * p.d * p.C_D_lateral * w * jnp.abs(w) * (0.5 * p.L) * wi
    return jnp.sum(q), jnp.sum(q * x)


def hull_forces(u, v, r, p: MMGParams):
    """Hull forces (X_H, Y_H, N_H) [N, N, N m] on the water-relative velocity."""
    U2 = u * u + v * v
    Uh2 = U2 + p.U_floor**2
    Uh = jnp.sqrt(Uh2)
    vp = v / Uh
    rp = r * p.L / Uh
    q = 0.5 * p.rho * p.L * p.d
    X = q * (-p.R0 * Uh * u + Uh2 * (p.X_vv * vp**2 + p.X_vr * vp * rp + p.X_rr * rp**2 + p.X_vvvv * vp**4))
    Y = (
        q
        * Uh2
        * (p.Y_v * vp + p.Y_r * rp + p.Y_vvv * vp**3 + p.Y_vvr * vp**2 * rp + p.Y_vrr * vp * rp**2 + p.Y_rrr * rp**3)
    )
    N = (
        q
        * p.L
        * Uh2
        * (p.N_v * vp + p.N_r * rp + p.N_vvv * vp**3 + p.N_vvr * vp**2 * rp + p.N_vrr * vp * rp**2 + p.N_rrr * rp**3)
    )
    # Smooth hand-over to the cross-flow model at low speed; s ~ 1 at service speed.
    s = U2 * U2 / (U2 * U2 + p.U_blend**4)
    Y_cf, N_cf = _cross_flow_drag(u, v, r, p)
    X_low = q * (-p.R0 * Uh * u)
    return s * X + (1.0 - s) * X_low, s * Y + (1.0 - s) * Y_cf, s * N + (1.0 - s) * N_cf


def _drift_angle(u, v):
    # Restricted to (-pi/2, pi/2) so a ship going astern is not treated as drifting at 180 deg.
    return jnp.arctan2(-v, jnp.abs(u) + 1e-9)


def propeller(u, v, r, n, p: MMGParams):
    """Propeller thrust T [N], X_P = (1 - t_P) T [N] and the propeller inflow u_P [m/s]."""
    Uh = jnp.sqrt(u * u + v * v + p.U_floor**2)
    beta_P = _drift_angle(u, v) - p.x_P * r * p.L / Uh
    C2 = jnp.where(beta_P > 0.0, p.C2_pos, p.C2_neg)
    one_minus_w = (1.0 - p.w_P0) * (1.0 + (1.0 - jnp.exp(-p.C1 * jnp.abs(beta_P))) * (C2 - 1.0))
    u_P = u * one_minus_w
    D = p.D_P
    thrust = p.rho * D**4 * (p.k0 * n * jnp.abs(n) + p.k1 * jnp.abs(n) * u_P / D + p.k2 * u_P * jnp.abs(u_P) / D**2)
    return thrust, (1.0 - p.t_P) * thrust, u_P


def rudder(u, v, r, delta, thrust, u_P, p: MMGParams):
    """Rudder forces (X_R, Y_R, N_R) and the rudder normal force F_N."""
    Uh = jnp.sqrt(u * u + v * v + p.U_floor**2)
    U = jnp.sqrt(u * u + v * v)
    eta = p.D_P / p.H_R
    u_Pf = jnp.maximum(u_P, 0.0)
    slip = jnp.sqrt(u_Pf**2 + jnp.maximum(8.0 * thrust / (p.rho * jnp.pi * p.D_P**2), 0.0) + 1e-12)
    u_R_ahead = p.epsilon * jnp.sqrt(eta * (u_Pf + p.kappa * (slip - u_Pf)) ** 2 + (1.0 - eta) * u_Pf**2)
    # Going astern the rudder sees the flow from behind, without propeller race.
    u_R = jnp.where(u_P >= 0.0, u_R_ahead, p.epsilon * u_P)
    beta_R = _drift_angle(u, v) - p.l_R * r * p.L / Uh
    gamma_R = jnp.where(beta_R < 0.0, p.gamma_R_neg, p.gamma_R_pos)
    v_R = U * gamma_R * beta_R
    alpha_R = delta - jnp.arctan2(v_R, jnp.abs(u_R))
    U_R2 = u_R**2 + v_R**2
    F_N = 0.5 * p.rho * p.A_R * U_R2 * p.f_alpha * jnp.sin(alpha_R)
    X_R = -(1.0 - p.t_R) * F_N * jnp.sin(delta)
    Y_R = -(1.0 + p.a_H) * F_N * jnp.cos(delta)
    N_R = -(p.x_R * p.L + p.a_H * p.x_H * p.L) * F_N * jnp.cos(delta)
    return X_R, Y_R, N_R, F_N


def total_forces(u, v, r, n, delta, p: MMGParams):
    """Sum of hull, propeller and rudder forces (X, Y, N) on the water-relative velocity."""
    X_H, Y_H, N_H = hull_forces(u, v, r, p)
    thrust, X_P, u_P = propeller(u, v, r, n, p)
    X_R, Y_R, N_R, _ = rudder(u, v, r, delta, thrust, u_P, p)
    return X_H + X_P + X_R, Y_H + Y_R, N_H + N_R


def accelerations(u, v, r, n, delta, p: MMGParams, external=(0.0, 0.0, 0.0)):
    """(du/dt, dv/dt, dr/dt) from the MMG equations of motion at midship.

    ``external`` adds environmental forces (wind, wave drift) as (X, Y, N) [N, N, N m].
    """
    X, Y, N = total_forces(u, v, r, n, delta, p)
    X = X + external[0]
    Y = Y + external[1]
    N = N + external[2]
    m = p.mass
    q = 0.5 * p.rho * p.L**2 * p.d
    m_x = p.m_x * q
    m_y = p.m_y * q
    J_z = p.J_z * 0.5 * p.rho * p.L**4 * p.d
    I_zG = m * (p.k_zz * p.L) ** 2
    rhs_u = X + (m + m_y) * v * r + p.x_G * m * r * r
    rhs_v = Y - (m + m_x) * u * r
    rhs_r = N - p.x_G * m * u * r
    # [[m+m_y, x_G m], [x_G m, I_zG + x_G^2 m + J_z]] [dv, dr] = [rhs_v, rhs_r]
    a11 = m + m_y
    a12 = p.x_G * m
    a22 = I_zG + p.x_G**2 * m + J_z
    det = a11 * a22 - a12 * a12
    du = rhs_u / (m + m_x)
    dv = (a22 * rhs_v - a12 * rhs_r) / det
    dr = (a11 * rhs_r - a12 * rhs_v) / det
    return du, dv, dr
