"""The 22 Imazu encounter cases (Imazu 1987, as used by Sawada, Sato & Majima 2021, J. Mar.
Sci. Technol. 26:509-524), scaled to the small-USV preset, as data for a held-out suite.

Source of the numbers: the case table as encoded in TUD_RL (``MarWaltz/TUD_RL``,
``tud_rl/envs/_envs/MMG_Imazu.py``, which follows Sawada et al.), cells read as each target
ship's course (deg, from north towards east: here from +x towards +y, the simulator's
psi) and whether it is the slow one (the overtaken ship, 5.6 of 14.4 kn).  The positions
come from the construction of that encoding: every ship, own ship (OS) included, is placed
so that all of them would meet at one point after ``t_meet`` seconds on straight courses
at constant speed, so every target starts with DCPA 0 and TCPA ``t_meet``; the goal lies
as far beyond the meeting point as the OS start lies before it.

Scaling (a choice, stated): the OS runs at ``os_speed`` = 2.0 m/s (the small USV's design
speed), fast targets at the same speed, the slow one at 2.0 x 5.6 / 14.4 = 0.78 m/s, and
``t_meet`` = 50 s, so the meeting point lies 100 m ahead and the route is 200 m long, the
length of the ``paper_*`` routes.  Cases 5 and 8, and 15 and 22, are the same in that
encoding; they are kept so that case numbers match the literature.
"""

from __future__ import annotations

import numpy as np

SLOW_RATIO = 5.6 / 14.4  # speed of the overtaken target relative to the others

# case -> ((course_deg, slow), ...) for its 1-3 target ships
CASES = {
    1: ((180, False),),
    2: ((270, False),),
    3: ((0, True),),
    4: ((45, False),),
    5: ((180, False), (270, False)),
    6: ((350, False), (315, False)),
    7: ((0, True), (315, False)),
    8: ((180, False), (270, False)),
    9: ((330, False), (270, False)),
    10: ((270, False), (15, False)),
    11: ((90, False), (330, False)),
    12: ((180, False), (315, False), (350, False)),
    13: ((180, False), (10, False), (45, False)),
    14: ((350, False), (315, False), (270, False)),
    15: ((0, True), (315, False), (270, False)),
    16: ((45, False), (90, False), (270, False)),
    17: ((0, True), (10, False), (315, False)),
    18: ((225, False), (345, False), (330, False)),
    19: ((15, False), (345, False), (225, False)),
    20: ((0, True), (345, False), (270, False)),
    21: ((345, False), (15, False), (270, False)),
    22: ((0, True), (315, False), (270, False)),
}
MAX_TARGETS = 3


def case(k: int, os_speed: float = 2.0, t_meet: float = 50.0) -> dict:
    """Imazu case ``k`` (1-22), OS at the origin heading +x.  Returns numpy arrays:
    ``os_start`` (x, y, psi) [m, m, rad], ``goal`` (x, y) [m], and per target ship
    ``ts_start`` [n, 3] (x, y, psi), ``ts_speed`` [n] [m/s]."""
    if k not in CASES:
        raise ValueError(f"imazu case={k!r} is invalid: choose 1-22")
    if not (os_speed > 0 and t_meet > 0):
        raise ValueError(f"os_speed={os_speed!r} and t_meet={t_meet!r} are invalid: both must be > 0")
    meet = np.array([os_speed * t_meet, 0.0])
    starts, speeds = [], []
    for course_deg, slow in CASES[k]:
        psi = np.deg2rad(course_deg)
        speed = os_speed * (SLOW_RATIO if slow else 1.0)
        xy = meet - speed * t_meet * np.array([np.cos(psi), np.sin(psi)])
        starts.append([xy[0], xy[1], np.arctan2(np.sin(psi), np.cos(psi))])
        speeds.append(speed)
    return {
        "os_start": np.zeros(3),
        "goal": 2.0 * meet,
        "ts_start": np.asarray(starts),
        "ts_speed": np.asarray(speeds),
    }
