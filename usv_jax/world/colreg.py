"""Rules of the road as pure functions: encounter geometry, CPA/TCPA, the COLREG encounter
type (Rules 13-15) and per-encounter compliance checks (Rules 8, 14, 16, 17).

Frame: the simulator's, x and y in metres with the heading psi measured from +x towards
+y, so a target at relative bearing beta in (0, pi) is on own ship's **starboard** side
(``world_to_body`` gives it a positive body y).  Angles are radians, wrapped to [-pi, pi).

Geometry of own ship (OS) and a target ship (TS):

- relative bearing ``beta`` = bearing of the TS from the OS minus the OS heading;
- contact angle ``alpha`` = bearing of the OS from the TS minus the TS heading;
- ``tcpa`` = -(p_r . v_r) / |v_r|^2 [s] and ``dcpa`` = |p_r + v_r tcpa| [m] with
  p_r = p_TS - p_OS and v_r = v_TS - v_OS (0 and the range when |v_r| is 0).

Classification (:func:`classify`), in the order that the DNV ship-traffic-generator and
MOOS-IvP use (overtaking first, then head-on, then crossing), only while the encounter is
a risk (0 < tcpa <= ``tcpa_max``, dcpa < ``dcpa_max``, range < ``range_max``):

- ``OVERTAKING`` (Rule 13, OS keeps clear): the OS comes up from more than 22.5 deg abaft
  the TS's beam, |alpha| > 112.5 deg, and sees the TS ahead, |beta| <= ``overtake_beta``;
- ``OVERTAKEN`` (Rule 13 from the other side; the OS stands on): |beta| > 112.5 deg and
  |alpha| <= ``overtake_beta``;
- ``HEAD_ON`` (Rule 14, both turn to starboard): |beta| <= ``head_on`` and
  |alpha| <= ``head_on``;
- ``GIVE_WAY`` (Rule 15, the TS on the OS's starboard side): 0 < beta < 112.5 deg and
  -112.5 deg < alpha <= ``crossing_margin``;
- ``STAND_ON`` (Rule 15 from the other side, Rule 17 applies): -112.5 < beta < 0 deg
  and -``crossing_margin`` <= alpha < 112.5 deg;
- ``NONE`` otherwise.

The widths are parameters (:class:`ColregParams`) because published implementations
disagree (head-on half-widths of 5 to 22.5 deg).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from flax import struct

from usv_jax import _validation as V
from usv_jax.world.obstacles import polygon_centres

NONE, HEAD_ON, GIVE_WAY, STAND_ON, OVERTAKING, OVERTAKEN = range(6)
ENCOUNTERS = ("none", "head_on", "give_way", "stand_on", "overtaking", "overtaken")


def stands_on(kinds):
    """Where own ship is the stand-on vessel of a latched encounter type (a crossing from
    port, or being overtaken): Rule 17 asks her to keep course and speed."""
    return (kinds == STAND_ON) | (kinds == OVERTAKEN)


# Why an encounter was judged non-compliant (the first failed check of :func:`compliance`).
VIOLATIONS = (
    "no_apparent_turn",
    "port_turn_first",
    "port_swing",
    "course_not_held",
    "speed_not_held",
    "port_turn_in_extremis",
    "unsafe",
)
_OWNER = "ColregParams"
_DEG = np.pi / 180.0


@struct.dataclass
class ColregParams:
    """Thresholds of the encounter classifier and the compliance checks (pytree leaves)."""

    head_on: float = 10.0 * _DEG  # half-width of the head-on sector on beta and alpha [rad]
    crossing_margin: float = 5.0 * _DEG  # how far alpha may pass dead ahead in a crossing [rad]
    overtake_beta: float = 67.5 * _DEG  # |beta| (or |alpha|) limit of an overtaking [rad]
    tcpa_max: float = 60.0  # a risk only if the CPA is at most this far ahead [s]
    dcpa_max: float = 20.0  # ... and closer than this [m]
    range_max: float = 120.0  # ... and the target nearer than this [m]
    safe_distance: float = 10.0  # a pass closer than this is a near miss [m]
    min_alteration: float = 15.0 * _DEG  # a course change that is "readily apparent" (Rule 8) [rad]
    stand_on_tolerance: float = 5.0 * _DEG  # heading drift a stand-on vessel may show [rad]
    speed_tolerance: float = 0.2  # relative speed change a stand-on vessel may show
    extremis_range: float = 25.0  # within this range the stand-on vessel must act (Rule 17(b)) [m]

    def __post_init__(self):
        for name in ("head_on", "crossing_margin", "overtake_beta", "min_alteration", "stand_on_tolerance"):
            V.in_range(_OWNER, name, getattr(self, name), 0.0, np.pi)
        for name in ("tcpa_max", "dcpa_max", "range_max", "safe_distance", "speed_tolerance", "extremis_range"):
            V.positive(_OWNER, name, getattr(self, name))


def wrap(angle):
    """``angle`` wrapped to [-pi, pi)."""
    return jnp.mod(angle + jnp.pi, 2.0 * jnp.pi) - jnp.pi


def cpa(p_rel, v_rel):
    """(tcpa [s], dcpa [m]) of a relative position p_TS - p_OS [m] and velocity
    v_TS - v_OS [m/s] (last axis 2).  Parallel equal-speed ships (|v_r| = 0): tcpa 0 and
    dcpa the range; both branches are finite, so gradients never turn NaN."""
    speed2 = jnp.sum(v_rel * v_rel, axis=-1)
    moving = speed2 > 1e-12
    tcpa = jnp.where(moving, -jnp.sum(p_rel * v_rel, axis=-1) / jnp.where(moving, speed2, 1.0), 0.0)
    closest = p_rel + v_rel * tcpa[..., None]
    return tcpa, jnp.sqrt(jnp.sum(closest * closest, axis=-1))


def cpa_ahead(p_rel, v_rel):
    """:func:`cpa`, with the range itself as the DCPA of a target whose CPA is already
    behind (tcpa <= 0: from here the range only opens)."""
    tcpa, dcpa = cpa(p_rel, v_rel)
    return tcpa, jnp.where(tcpa <= 0.0, jnp.sqrt(jnp.sum(p_rel * p_rel, axis=-1)), dcpa)


def geometry(p_os, psi_os, v_os, p_ts, psi_ts, v_ts) -> dict:
    """Encounter geometry of a target (positions [m, last axis 2], headings [rad], world
    velocities over ground [m/s]): range, beta, alpha, tcpa, dcpa."""
    p_rel, v_rel = p_ts - p_os, v_ts - v_os
    bearing = jnp.arctan2(p_rel[..., 1], p_rel[..., 0])
    tcpa, dcpa = cpa(p_rel, v_rel)
    return {
        "range": jnp.sqrt(jnp.sum(p_rel * p_rel, axis=-1)),
        "beta": wrap(bearing - psi_os),
        "alpha": wrap(bearing + jnp.pi - psi_ts),
        "tcpa": tcpa,
        "dcpa": dcpa,
    }


def _approaching(g: dict, params: ColregParams):
    """The CPA lies ahead within ``tcpa_max`` and the target is nearer than ``range_max``."""
    return (g["tcpa"] > 0.0) & (g["tcpa"] <= params.tcpa_max) & (g["range"] < params.range_max)


def classify(g: dict, params: ColregParams):
    """The encounter type (int32, one of NONE..OVERTAKEN) of a :func:`geometry`."""
    beta, alpha = g["beta"], g["alpha"]
    abeam = 112.5 * _DEG
    risk = _approaching(g, params) & (g["dcpa"] < params.dcpa_max)
    overtaking = (jnp.abs(alpha) > abeam) & (jnp.abs(beta) <= params.overtake_beta)
    overtaken = (jnp.abs(beta) > abeam) & (jnp.abs(alpha) <= params.overtake_beta)
    head_on = (jnp.abs(beta) <= params.head_on) & (jnp.abs(alpha) <= params.head_on)
    give_way = (beta > 0.0) & (beta < abeam) & (alpha > -abeam) & (alpha <= params.crossing_margin)
    stand_on = (beta < 0.0) & (beta > -abeam) & (alpha >= -params.crossing_margin) & (alpha < abeam)
    kind = jnp.select(
        [overtaking, overtaken, head_on, give_way, stand_on], [OVERTAKING, OVERTAKEN, HEAD_ON, GIVE_WAY, STAND_ON], NONE
    )
    return jnp.where(risk, kind, NONE).astype(jnp.int32)


def encounter_entry(kinds) -> tuple[int, int]:
    """(type, step) of an encounter's entry: the first non-NONE of its per-step types
    (latched there, so the label does not flicker once own ship starts to turn); (NONE, 0)
    if it never formed."""
    kinds = np.asarray(kinds)
    active = np.flatnonzero(kinds != NONE)
    return (int(kinds[active[0]]), int(active[0])) if active.size else (NONE, 0)


def encounter_type(kinds) -> int:
    """The type an encounter is judged by (see :func:`encounter_entry`)."""
    return encounter_entry(kinds)[0]


def compliance(kind: int, psi_os, speed_os, distance, start: int, params: ColregParams) -> dict:
    """Whether own ship's manoeuvre in one encounter is the one the rules ask for.

    ``psi_os`` [rad] and ``speed_os`` [m/s] are own ship's heading and speed per step,
    ``distance`` the range to the target per step [m], ``start`` the step the encounter
    was first classified (its entry).  The encounter ends at the closest approach after
    entry.  Checks (host-side numpy; one verdict per encounter):

    - every type: ``safe`` = the minimum distance is at least ``safe_distance``;
    - ``HEAD_ON`` and ``GIVE_WAY`` (Rules 14, 15, 16, 8): the first heading change of at
      least ``min_alteration`` after entry is to starboard (positive), and own ship never
      turns to port by ``min_alteration`` before the closest approach; no such change at
      all is a violation (no readily apparent action);
    - ``STAND_ON`` and ``OVERTAKEN`` (Rule 17(a)): heading within ``stand_on_tolerance`` and
      speed within ``speed_tolerance`` (relative) of their values at entry, until the
      range falls below ``extremis_range`` (Rule 17(b): then she must act); for STAND_ON
      (a crossing from port) a later action must not be a port turn (Rule 17(c));
    - ``OVERTAKING`` (Rule 13): keeping clear, i.e. ``safe``.

    Returns ``{"safe", "compliant", "violation", "min_distance", "cpa_step"}``
    (``compliant`` includes ``safe``); ``violation`` names the first check that failed, in
    :data:`VIOLATIONS` (``""`` when compliant, ``"unsafe"`` when only the distance failed)."""
    psi, speed, dist = (np.asarray(x, np.float64) for x in (psi_os, speed_os, distance))
    cpa_step = start + int(np.argmin(dist[start:]))
    min_distance = float(dist[start:].min())
    safe = min_distance >= params.safe_distance
    turn = np.asarray(wrap(psi[start : cpa_step + 1] - psi[start]), np.float64)  # + = starboard
    big = float(params.min_alteration)
    violation = ""
    if kind in (HEAD_ON, GIVE_WAY):
        apparent = np.flatnonzero(np.abs(turn) >= big)
        if apparent.size == 0:
            violation = "no_apparent_turn"
        elif turn[apparent[0]] < 0:
            violation = "port_turn_first"
        elif turn.min() <= -big:
            violation = "port_swing"
    elif kind in (STAND_ON, OVERTAKEN):
        free = np.flatnonzero(dist[start : cpa_step + 1] < params.extremis_range)
        end = int(free[0]) if free.size else turn.size
        v0 = max(float(speed[start]), 1e-6)
        if np.abs(turn[:end]).max(initial=0.0) > params.stand_on_tolerance:
            violation = "course_not_held"
        elif np.abs(speed[start : start + end] / v0 - 1.0).max(initial=0.0) > params.speed_tolerance:
            violation = "speed_not_held"
        elif kind == STAND_ON and turn[end:].min(initial=0.0) <= -big:
            violation = "port_turn_in_extremis"
    if not violation and not safe:
        violation = "unsafe"
    return {
        "safe": bool(safe),
        "compliant": not violation,
        "violation": violation,
        "min_distance": min_distance,
        "cpa_step": cpa_step,
    }


def targets_of(obstacles):
    """(centres [K, 2], headings [K], velocities over ground [K, 2], mask [K]) of the target
    vessels of one obstacle set: the moving polygons with a cruise velocity."""
    mask = obstacles.poly_mask & obstacles.poly_moving & (jnp.sum(obstacles.poly_cruise**2, axis=-1) > 0)
    centres = polygon_centres(obstacles)
    heading = jnp.arctan2(obstacles.poly_cruise[..., 1], obstacles.poly_cruise[..., 0])
    return centres, heading, obstacles.poly_velocity, mask


def step_encounters(p_os, psi_os, v_os, obstacles, params: ColregParams, with_geometry: bool = False):
    """(range [K] m between own ship and each target's centre, encounter type [K]) of one
    step; types are NONE and ranges inf for empty target slots.  ``with_geometry`` adds the
    :func:`geometry` dict and the slot mask."""
    centres, heading, velocity, mask = targets_of(obstacles)
    g = geometry(p_os, psi_os, v_os, centres, heading, velocity)
    out = (jnp.where(mask, g["range"], jnp.inf), jnp.where(mask, classify(g, params), NONE))
    return (*out, g, mask) if with_geometry else out


def passed(g: dict, kinds):
    """The target of each encounter (latched types ``kinds``) is past: its CPA lies behind
    (tcpa <= 0) and it is abaft own ship's beam, or, for a ship overtaking own ship (which
    ends up ahead), its CPA lies behind.  TCPA alone is not enough: an early turn away from
    a crossing target can make the CPA "now" while the target is still ahead, which would
    end a stand-on encounter, and its penalty, at will."""
    abaft = jnp.abs(g["beta"]) > 0.5 * jnp.pi
    return (g["tcpa"] <= 0.0) & (abaft | (kinds == OVERTAKEN))


def latch(previous, kinds, is_past):
    """Encounter types held from entry until the target is past (:func:`passed`), so that
    own ship's avoiding turn, which moves the target out of the head-on or crossing sector,
    does not end the encounter (the label flicker of per-step classifiers)."""
    return jnp.where((previous != NONE) & ~is_past, previous, kinds).astype(jnp.int32)


def reward_terms(
    p_os,
    psi_os,
    speed_os,
    v_os,
    obstacles,
    latched,
    entry_heading,
    entry_speed,
    params: ColregParams,
    cpa_distance,
    stand_on_cap,
    verdicts,
    episode_ends,
):
    """The optional COLREG reward terms of one step (see :mod:`usv_jax.env.reward`), the
    updated latched types [K], and own ship's heading [rad] and speed through the water
    ``speed_os`` [m/s] at each latched encounter's entry [K].  The terms on own ship's
    manoeuvre are judged against those entry values, as the compliance checks are
    (:func:`compliance`):

    - ``colreg_port`` = -clip(-wrap(psi - psi_entry) / ``min_alteration``, 0, 1) for the
      worst target latched head-on or give-way: 0 while own ship is on or to starboard of
      her heading at entry, -1 once she is ``min_alteration`` (15 deg) to port of it
      (Rules 14-16: a starboard alteration, never a swing to port);
    - ``colreg_stand_on`` = -clip(max(|wrap(psi - psi_entry)| / ``stand_on_tolerance``,
      |speed / speed_entry - 1| / ``speed_tolerance``), 0, ``stand_on_cap``) for the worst target latched
      stand-on or overtaken and still beyond ``extremis_range``: 0 on the entry heading
      and speed, -1 at either tolerance (5 deg, 20%), and on to -``stand_on_cap`` (Rule
      17(a): keep course *and speed*; a term on the heading alone taught policies to stop
      instead of turning);
    - ``colreg_extremis`` = the ``colreg_port`` measure for the worst target latched
      stand-on and within ``extremis_range`` (Rule 17(c): when she must act, a stand-on
      vessel does not turn to port for a vessel on her own port side);
    - ``colreg_cpa`` = -sum over targets at risk of exp(-dcpa / cpa_distance), where a
      target own ship stands on for counts only once it is within ``extremis_range``
      (before that the rules leave the avoiding to the other vessel, so an early
      stand-on manoeuvre must not pay);
    - ``colreg_verdict`` = the sum over the encounters that end at this step (the target
      is past, :func:`passed`, or the episode ends) of +1 if own ship kept every rule of
      :func:`compliance` through it and -1 if not: the compliance metric itself as a
      reward, at the step it is decided.  The checks run online on each step's range and
      heading (:func:`update_verdicts`), from entry until the target is past, where the
      metric judges the recorded track from entry to the closest approach.

    ``verdicts`` is the (broken, turned, extremis) triple of :func:`update_verdicts` (bool
    [K] each) and is returned updated after the types, headings and
    speeds; ``episode_ends`` (bool) ends every encounter still latched."""
    ranges, kinds, g, mask = step_encounters(p_os, psi_os, v_os, obstacles, params, with_geometry=True)
    is_past = passed(g, latched)
    new = jnp.where(mask, latch(latched, kinds, is_past), NONE)
    entered = (new != NONE) & (latched == NONE)
    entry_heading = jnp.where(entered, psi_os, entry_heading)
    entry_speed = jnp.where(entered, speed_os, entry_speed)
    off_course = wrap(psi_os - entry_heading)  # + = to starboard of the entry heading
    give_way = mask & ((new == HEAD_ON) | (new == GIVE_WAY))
    standing_on = mask & stands_on(new) & (ranges >= params.extremis_range)
    in_extremis = mask & (new == STAND_ON) & (ranges < params.extremis_range)
    port = jnp.clip(-off_course / params.min_alteration, 0.0, 1.0)
    # From 0, not from the tolerance: a term that is flat inside the band leaves a policy
    # hovering just beyond it (measured on the validation suites, 2026-12-15).
    off_speed = jnp.abs(speed_os / jnp.maximum(entry_speed, 1e-3) - 1.0)
    drift = jnp.clip(
        jnp.maximum(jnp.abs(off_course) / params.stand_on_tolerance, off_speed / params.speed_tolerance),
        0.0,
        stand_on_cap,
    )
    risk = mask & _approaching(g, params) & ~standing_on
    # The encounter latched before this step ends if its target is now past (or the
    # episode ends); its verdict is the one kept up to the step before.
    ends = mask & (latched != NONE) & (is_past | episode_ends)
    kept = kept_rules(verdicts, latched)
    verdicts = update_verdicts(verdicts, new, entered, ranges, off_course, off_speed, params)
    terms = {
        "colreg_port": -jnp.max(jnp.where(give_way, port, 0.0)),
        "colreg_stand_on": -jnp.max(jnp.where(standing_on, drift, 0.0)),
        "colreg_extremis": -jnp.max(jnp.where(in_extremis, port, 0.0)),
        "colreg_cpa": -jnp.sum(jnp.where(risk, jnp.exp(-g["dcpa"] / cpa_distance), 0.0)),
        "colreg_verdict": jnp.sum(jnp.where(ends, jnp.where(kept, 1.0, -1.0), 0.0)),
    }
    return terms, new, entry_heading, entry_speed, verdicts


def kept_rules(verdicts, kinds):
    """Whether each encounter of types ``kinds`` [K], with ``verdicts`` so far
    (:func:`update_verdicts`), would be compliant if it ended now: no rule broken and, for
    a head-on or give-way one, an apparent starboard alteration made."""
    broken, turned, _ = verdicts
    return ~broken & (turned | ((kinds != HEAD_ON) & (kinds != GIVE_WAY)))


def update_verdicts(verdicts, kinds, entered, ranges, off_course, off_speed, params: ColregParams):
    """One step of each latched encounter's compliance verdict, the checks of
    :func:`compliance` run online.  ``verdicts`` = (broken, turned, extremis), bool [K]:
    a rule of the encounter has been broken; (head-on, give-way) own ship has made a
    readily apparent alteration to starboard; (stand-on, overtaken) the range has fallen
    below ``extremis_range``, after which she must act.  ``kinds`` are the latched types
    after this step, ``entered`` the encounters that began at it, ``off_course`` [rad, +
    starboard] and ``off_speed`` (relative) own ship's change since each one's entry.
    A head-on or give-way encounter is kept if it ends unbroken and turned."""
    broken, turned, extremis = (jnp.where(entered, False, v) for v in verdicts)
    active = kinds != NONE
    give_way = (kinds == HEAD_ON) | (kinds == GIVE_WAY)
    stand_on = stands_on(kinds)
    extremis = extremis | (stand_on & (ranges < params.extremis_range))
    port = off_course <= -params.min_alteration
    drifted = (jnp.abs(off_course) > params.stand_on_tolerance) | (off_speed > params.speed_tolerance)
    broken = broken | (
        active
        & (
            (ranges < params.safe_distance)
            | (give_way & port)  # a port turn first, or a swing to port after the starboard one
            | (stand_on & ~extremis & drifted)  # Rule 17(a): course and speed not held
            | ((kinds == STAND_ON) & extremis & port)  # Rule 17(c)
        )
    )
    turned = turned | (active & give_way & (off_course >= params.min_alteration))
    return broken, turned, extremis


def episode_report(kinds, ranges, psi_os, speed_os, params: ColregParams) -> list:
    """Per-target verdicts of one episode from its per-step arrays (host numpy): ``kinds``
    and ``ranges`` [T, K], own ship's heading and speed [T] (the steps the episode lasted).
    A target that never formed an encounter is reported with type ``none``."""
    out = []
    kinds, ranges = np.asarray(kinds), np.asarray(ranges, np.float64)
    for k in range(kinds.shape[1]):
        if not np.isfinite(ranges[:, k]).any():
            continue  # an empty slot
        kind, entry = encounter_entry(kinds[:, k])
        verdict = compliance(kind, psi_os, speed_os, ranges[:, k], entry, params)
        out.append({"type": ENCOUNTERS[kind], **verdict})
    return out
