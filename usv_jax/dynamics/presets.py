"""Vessel presets in MMG form.

- :func:`kvlcc2_l7` — the KVLCC2 tanker, 7 m model (L/45.714 of full scale), with the
  coefficients of Yasukawa & Yoshimura (2015), Tables 2-4, as collected and cross-checked
  in ``shared/reference/mmg_and_marine.md`` §1.2 (x'_P = -0.48 as in the paper).  Rudder rate
  15.68 deg/s, approach speed 1.179 m/s (Fn 0.142), SIMMAN 2020 case 1.2.
- :func:`small_usv` — a 4 m single-screw USV.  No published MMG coefficient set exists
  for a small USV, so this preset keeps the non-dimensional KVLCC2 L7 hull, propeller
  and rudder-interaction coefficients and scales the geometry to L = 4 m (a geometric
  scale 4/7, all lengths, areas and volume scaled accordingly), then gives it a larger
  rudder (twice the scaled area) and a faster servo (30 deg/s), as small craft have,
  and a service speed of 2.0 m/s.  It is a plausible, self-consistent MMG vessel for RL,
  not a model of a particular boat.
"""

from __future__ import annotations

import numpy as np

from usv_jax.dynamics.mmg import MMGParams


def kvlcc2_l7() -> MMGParams:
    """KVLCC2 L7 model (L = 7 m).  The propeller limit is 2x the self-propulsion speed."""
    return MMGParams(n_max=20.0, n_min=-10.0, n_rate=10.0)


def small_usv() -> MMGParams:
    """4 m USV derived from KVLCC2 L7 by geometric scaling (see the module docstring)."""
    s = 4.0 / 7.0
    base = MMGParams()
    return base.replace(
        L=base.L * s,
        B=base.B * s,
        d=base.d * s,
        displacement=base.displacement * s**3,
        x_G=base.x_G * s,
        D_P=base.D_P * s,
        H_R=base.H_R * s,
        A_R=2.0 * base.A_R * s**2,
        A_F=base.A_F * s**2,
        A_L=base.A_L * s**2,
        design_speed=2.0,
        n_max=50.0,
        n_min=-25.0,
        n_rate=25.0,
        delta_max=float(np.deg2rad(35.0)),
        delta_rate=float(np.deg2rad(30.0)),
        U_floor=0.03,
        U_blend=0.15,
    )


PRESETS = {"kvlcc2_l7": kvlcc2_l7, "small_usv": small_usv}


def get(name: str) -> MMGParams:
    try:
        return PRESETS[name]()
    except KeyError:
        raise ValueError(f"vessel preset {name!r} is unknown: choose one of {sorted(PRESETS)}") from None
