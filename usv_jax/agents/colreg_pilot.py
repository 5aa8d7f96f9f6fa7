"""A scripted COLREG pilot on the ego observation with AIS target blocks: a rule-based
baseline for the traffic families, and the teacher PPO can imitate (kickstarting,
``PPOConfig.teacher="colreg_pilot"``).

It reads what a trained policy reads (``USVEnv(obs_mode="ego", target_obs="ais_encounter")``:
each target's relative position and velocity and the encounter type the env latched for
it, :mod:`usv_jax.env.observation`) and keeps a heading estimate of its own (the yaw rate
integrated by the trapezoidal rule, since the observation has no absolute heading).  Each
control period it scores candidate courses (``candidates`` of them, -90 to +90 deg from
the present heading), predicting every target's CPA as if own ship sailed that course at
her present speed and the target kept its velocity, and steers (PD on the heading) for
the allowed course nearest the goal's bearing:

- **give way** (a head-on, give-way or overtaking target whose CPA lies ahead; Rules
  13-16): allowed are the courses that pass every such target at least ``clear_m`` off (or
  whose CPA is behind); for head-on and give-way also only courses at least
  ``min_turn_deg`` to starboard of the heading the encounter began at (Rule 8: readily
  apparent, and never to port), until the CPA is past;
- **stand on** (a stand-on or overtaken target whose CPA lies ahead, and nothing to give
  way to; Rule 17): hold the heading the encounter began with; while the CPA is under
  ``clear_m``, the course within ``hold_deg`` of it and the propeller speed of
  ``STAND_ON_SPEEDS`` (cruise, -15%, +15%) that pass widest (inside the checks' 5 deg and 20%); once
  the target is within ``extremis_m``, the course of largest CPA at most
  ``-extremis_turn_deg`` to port of that heading (17(b); 17(c) faults a port turn of 15
  deg);
- otherwise steer for the goal.

Giving way comes first: a target to give way to ends standing on for another.  With
``rule17_first`` the order is the other way: while a target own ship stands on for is
beyond ``extremis_m``, the pilot holds course and speed (within the band above, passing
every target ahead widest) even when another asks it to give way, and the give-way turn
waits until every stand-on target is within ``extremis_m`` or past, unless a target at
risk comes within ``deadline_m``, or one to give way to within ``give_way_deadline_m``; a
give-way turn under way is first made readily apparent (``min_turn_deg`` off its origin).
:data:`PILOTS` names the variants (``PPOConfig.teacher``).

With ``anticipate_m`` > 0 the pilot also classifies, itself, the targets the env has not
latched yet (the checks' classifier on the observed geometry, reaching ``anticipate_m``
instead of 120 m; latched in the carry until the target is past), and acts on those
encounters as on the latched ones; it needs a target list reaching that far
(``USVEnv(target_range=...)``).  Tried on the validation suites (no gain: the fourth round
of ``experiments/colreg_pilot_tune.py``); off by default.

With ``steering="course"`` (``for_env`` takes the env's ``USVEnv.steering``) the action's
second entry is the set course itself, relative to the goal's bearing in units of
``course_range`` (the env's ``USVEnv.course_range``; the env's autopilot, with the same
gains, turns it into the rudder), so a held course is a constant action for a student to
imitate; the manoeuvres are the same.

With ``hold_damping`` above the course autopilot's yaw damping (1), a rudder-steering pilot
damps its yaw that many times while it holds a stand-on course before action is due (an
encounter is judged from the heading at its entry, so a turn under way then must stop);
``seek_limit_deg`` caps the course error of a turn for the goal.  Both were tried on the
validation suites (the sixth and seventh rounds of ``experiments/colreg_pilot_tune.py``):
neither keeps the course of an encounter that begins inside a turn, which drifts past the
checks' 5 deg within one control period; off by default.  With ``seek_clear`` the pilot
seeks the goal only on the course nearest it that passes every target ahead at least
``clear_m`` off (any course if none does), so that its own turn back to the goal does not
create the risk of an encounter that would begin inside that turn; two more of 100 on the
validation suites (the eighth round), off by default.  ``emergency_m`` (with
``rule17_first``) is the predicted CPA under which a target within a deadline ends the
stand-on hold (``clear_m`` by default, the risk the pilot gives way for); ``hold_slow`` holds
a stand-on course at the band's slowest speed while a target at risk asks for a give-way
turn, so that it is reached later and the hold may last until the stand-on target is in
extremis (the tenth and eleventh rounds: the first changes nothing, the second two more of
100 with the deadlines at 17.5 m); ``hold_for_give_way`` chooses that hold's course and speed
by the widest pass of the targets that ask for a give-way turn (not of every target ahead:
the stand-on target on its collision course otherwise sets the minimum), and
``band_courses`` adds that many courses spanning the hold's band about the encounter's
origin to the grid (whose courses, 5 deg apart from the heading, leave one or two in the
band); together with ``hold_slow``, 60 of 100 (the thirteenth round); off by default.

The propeller otherwise holds ``cruise_throttle`` (the env's start revolutions: a
stand-on vessel keeps her speed).  Pure and jittable, with the evaluator's policy
interface (``init_carry``, ``act``), so ``usv_jax.evaluation.evaluate_params`` judges it by
the same checks as a trained policy.  The defaults were set on the validation suites
(``colreg_*_val``) alone.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from usv_jax.agents.plan_teacher import SEEK_GAIN, YAW_DAMPING  # the gains of the scripted plans
from usv_jax.env import observation as obs_lib
from usv_jax.env.usv_env import COURSE_RANGE, STEERING, course_action
from usv_jax.world import colreg

_DEG = np.pi / 180.0
# Speeds a stand-on pilot may choose, as fractions of the cruise propeller speed, within
# Rule 17's band (the checks allow 20%).
STAND_ON_SPEEDS = (1.0, 0.85, 1.15)
CRUISE = 0  # the index of the present speed in STAND_ON_SPEEDS
# Target lists the pilot reads: it needs the latched encounter types; the heading entry of
# "ais_encounter_heading" (own heading against the encounter's entry) it keeps itself, the
# CPA entries of "ais_encounter_heading_cpa" and the extremis switch it computes itself.
PILOT_TARGET_OBS = (
    "ais_encounter",
    "ais_encounter_heading",
    "ais_encounter_heading_cpa",
    "ais_encounter_heading_cpa_extremis",
)
# The named pilots (PPOConfig.teacher): their options beyond the defaults.
# ``colreg_pilot_rule17`` stands on before it gives way (``rule17_first``); its deadlines
# were the pick on colreg_converging_val + colreg_mixed_val (most episodes passed and
# compliant over both, among the variants with success >= 0.9 on both: 51 of 100, the
# default pilot 44), never on a test suite.
# ``colreg_pilot_rule17_late`` waits for a target to give way to until it is within 20 m,
# as for any target at risk: the variant of that pick's tuning with the most episodes passed
# and compliant (54 of 100), left out of the pick by its success of 0.84 on
# colreg_mixed_val; as a teacher it shows a student, whose own return keeps it safe, the
# stand-on hold in a crossing from both sides (a give-way turn at 35 m breaks Rule 17(a)
# for a target standing on at the same range).
# ``colreg_pilot_rule17_late_damped`` is that pilot with the yaw damped 4 times while it holds
# a stand-on course (``hold_damping``): 55 of 100 on the same suites (stand-on compliance on
# colreg_mixed_val 0.39 against 0.35), the sixth round of experiments/colreg_pilot_tune.py;
# as a teacher its students tie the late pilot's on the four validation seeds (49.25 each).
# ``colreg_pilot_rule17_late_clear`` seeks the goal only on courses that pass every target
# ahead clear_m off (``seek_clear``): 56 of 100, the eighth round.
# ``colreg_pilot_rule17_late_slow`` is that pilot holding a stand-on course at the band's
# slowest speed while a target at risk asks it to give way (``hold_slow``), both deadlines
# at 17.5 m: 58 of 100, 13 of the 44 conflict episodes (the clear pilot 11), the eleventh
# round; success 0.94 / 0.84.
# ``colreg_pilot_rule17_late_band`` is that pilot choosing its stand-on hold among 5 more
# courses spanning the 4 deg band about the encounter's origin (``band_courses``; the grid's
# are 5 deg apart from the present heading) and passing widest the targets that ask it to
# give way (``hold_for_give_way``): 60 of 100, 14 of the 44 conflicts, success 0.96 / 0.88,
# the thirteenth round.
_LATE = {"rule17_first": True, "deadline_m": 20.0, "give_way_deadline_m": 20.0}
PILOTS = {
    "colreg_pilot": {},
    "colreg_pilot_rule17": {"rule17_first": True, "deadline_m": 20.0, "give_way_deadline_m": 35.0},
    "colreg_pilot_rule17_late": _LATE,
    "colreg_pilot_rule17_late_damped": _LATE | {"hold_damping": 4.0},
    "colreg_pilot_rule17_late_clear": _LATE | {"seek_clear": True},
    "colreg_pilot_rule17_late_slow": _LATE
    | {"seek_clear": True, "hold_slow": True, "deadline_m": 17.5, "give_way_deadline_m": 17.5},
    "colreg_pilot_rule17_late_band": _LATE
    | {
        "seek_clear": True,
        "hold_slow": True,
        "deadline_m": 17.5,
        "give_way_deadline_m": 17.5,
        "band_courses": 5,
        "hold_for_give_way": True,
    },
}


def pilot_layout(env, params) -> tuple:
    """The first arguments of the scripted pilots for ``env`` (and its ``params``): the ego
    observation's layout (rays, ray velocity, target slots) and scales (the target list's
    range [m], the design speed [m/s]), the hull length [m] and the control period [s]."""
    v = params.vessel
    return env.lidar.n_rays, env.ray_velocity, env.pool.n_polygons, env.target_range, v.design_speed, v.L, params.dt


def read_targets(obs, offset: int, n_targets: int, block: int, range_max: float, design_speed: float):
    """Per target slot of one ego observation whose target list (``block`` entries a slot)
    starts at ``offset``: seen, range [m], relative position [m] and velocity over ground
    [m/s] in the body frame (x ahead, y to starboard), the latched encounter type, and own
    heading against the encounter's entry in units of ``min_alteration`` (the
    ``"ais_encounter_heading"`` entry; zeros for a list without it)."""
    t = obs[offset : offset + n_targets * block].reshape(n_targets, block)
    p = t[:, 1:3] * range_max
    kind = jnp.where(jnp.any(t[:, 7:12] > 0.5, -1), jnp.argmax(t[:, 7:12], -1) + 1, colreg.NONE)
    turned = t[:, 12] if block > 12 else jnp.zeros((n_targets,), obs.dtype)
    return t[:, 0] > 0.5, jnp.linalg.norm(p, axis=-1), p, t[:, 3:5] * design_speed, kind, turned


def standing_on(env):
    """For ``env`` (ego observation with a target list of :data:`PILOT_TARGET_OBS`): a
    function of observations ``[..., obs]`` to bool ``[...]``, whether own ship stands on
    (a seen target's latched encounter is stand-on or overtaken: Rule 17 asks her to keep
    course and speed).  None where the observation has no encounter types."""
    if env.obs_mode != "ego" or env.target_obs not in PILOT_TARGET_OBS:
        return None
    offset = obs_lib.observation_size("ego", env.lidar.n_rays, env.ray_velocity)  # where the target list starts
    n_targets, block = env.pool.n_polygons, obs_lib.target_block_size(env.target_obs)

    def stands_on(obs):
        flat = obs.reshape(-1, obs.shape[-1])
        seen, _, _, _, kind, _ = jax.vmap(lambda o: read_targets(o, offset, n_targets, block, 1.0, 1.0))(flat)
        on = seen & colreg.stands_on(kind)
        return jnp.any(on, axis=-1).reshape(obs.shape[:-1])

    return stands_on


@struct.dataclass
class PilotCarry:
    psi: jax.Array  # [n] heading estimate since the episode began [rad, + = starboard]
    yaw: jax.Array  # [n] the previous observation's r L / U0
    ref: jax.Array  # [n] the set course of the current manoeuvre [rad, same frame as psi]
    origin: jax.Array  # [n] the heading the current manoeuvre began at [rad, same frame]
    mode: jax.Array  # [n] int32: 0 seeking the goal, 1 giving way, 2 standing on
    foreseen: jax.Array  # [n, K] int32: the pilot's own encounter types (``anticipate_m``), latched


class ColregPilot:
    """See the module docstring.  ``n_rays``, ``ray_velocity`` and ``n_targets`` give the
    observation layout; ``range_max`` [m] and ``design_speed`` [m/s] its scales (the env's
    ``target_range`` and ``vessel.design_speed``), ``length`` [m] the hull's, ``dt``
    the control period [s]."""

    def __init__(
        self,
        n_rays: int,
        ray_velocity: bool,
        n_targets: int,
        range_max: float,
        design_speed: float,
        length: float,
        dt: float,
        clear_m: float = 25.0,
        extremis_m: float = 25.0,
        min_turn_deg: float = 20.0,
        candidates: int = 37,
        cruise_throttle: float = 1.0,
        hold_deg: float = 4.0,
        extremis_turn_deg: float = -10.0,
        rule17_first: bool = False,
        extremis_speeds: tuple = STAND_ON_SPEEDS,
        deadline_m: float = 25.0,
        give_way_deadline_m: float = 25.0,
        steering: str = "rudder",
        target_obs: str = "ais_encounter",
        course_range: float = COURSE_RANGE,
        anticipate_m: float = 0.0,
        hold_damping: float = YAW_DAMPING,
        seek_limit_deg: float = 180.0,
        seek_clear: bool = False,
        emergency_m: float | None = None,
        hold_slow: bool = False,
        hold_for_give_way: bool = False,
        band_courses: int = 0,
    ):
        if target_obs not in PILOT_TARGET_OBS:
            raise ValueError(f"ColregPilot.target_obs={target_obs!r} is invalid: choose one of {PILOT_TARGET_OBS}")
        self.offset = obs_lib.observation_size("ego", n_rays, ray_velocity)  # where the target list starts
        self.block = obs_lib.target_block_size(target_obs)
        self.n_targets = n_targets
        self.range_max, self.u0, self.length, self.dt = float(range_max), float(design_speed), float(length), float(dt)
        self.clear, self.extremis = float(clear_m), float(extremis_m)
        self.min_turn, self.candidates = min_turn_deg * _DEG, int(candidates)
        self.cruise, self.hold_deg = float(cruise_throttle), hold_deg * _DEG
        self.extremis_turn = extremis_turn_deg * _DEG
        self.rule17_first, self.deadline = bool(rule17_first), float(deadline_m)
        self.give_way_deadline = float(give_way_deadline_m)
        self.extremis_speeds = tuple(float(x) for x in extremis_speeds)
        if steering not in STEERING:
            raise ValueError(f"ColregPilot.steering={steering!r} is invalid: choose one of {STEERING}")
        self.steering = steering
        self.course_range = float(course_range)  # the env's set course of the action +1 [rad]
        if not (isinstance(anticipate_m, (int, float)) and anticipate_m >= 0.0):
            raise ValueError(f"ColregPilot.anticipate_m={anticipate_m!r} is invalid: metres >= 0 (0: off)")
        # The checks' thresholds, with the classifier reaching anticipate_m instead of range_max.
        self.foresight = colreg.ColregParams(range_max=float(anticipate_m)) if anticipate_m > 0.0 else None
        if not (isinstance(hold_damping, (int, float)) and hold_damping >= YAW_DAMPING):
            raise ValueError(
                f"ColregPilot.hold_damping={hold_damping!r} is invalid: a yaw damping >= {YAW_DAMPING} "
                "(rudder per unit of r L / U0; the course autopilot's)"
            )
        if steering == "course" and hold_damping != YAW_DAMPING:
            raise ValueError(
                f"ColregPilot.hold_damping={hold_damping!r} is invalid with steering='course': "
                f"the env's autopilot damps the yaw ({YAW_DAMPING}); use steering='rudder'"
            )
        self.hold_damping = float(hold_damping)
        # The default, 180 deg, leaves the goal's bearing as it is (no cap).
        if not (isinstance(seek_limit_deg, (int, float)) and 0.0 < seek_limit_deg <= 180.0):
            raise ValueError(f"ColregPilot.seek_limit_deg={seek_limit_deg!r} is invalid: degrees in (0, 180]")
        self.seek_limit = float(seek_limit_deg) * _DEG
        self.seek_clear = bool(seek_clear)
        # None: a target is a danger that ends the stand-on hold when it would pass closer than
        # clear_m (the risk the pilot gives way for), as before the option existed.
        emergency_m = clear_m if emergency_m is None else emergency_m
        if not (isinstance(emergency_m, (int, float)) and 0.0 < emergency_m <= clear_m):
            raise ValueError(
                f"ColregPilot.emergency_m={emergency_m!r} is invalid: metres in (0, clear_m={clear_m}] (None: clear_m)"
            )
        self.emergency = float(emergency_m)
        self.hold_slow = bool(hold_slow)
        if self.hold_slow and not self.rule17_first:
            raise ValueError("ColregPilot.hold_slow=True is invalid without rule17_first=True (it slows the hold)")
        self.hold_for_give_way = bool(hold_for_give_way)
        if self.hold_for_give_way and not self.rule17_first:
            raise ValueError(
                "ColregPilot.hold_for_give_way=True is invalid without rule17_first=True (it steers the hold)"
            )
        if not (isinstance(band_courses, int) and band_courses >= 0):
            raise ValueError(f"ColregPilot.band_courses={band_courses!r} is invalid: an int >= 0 (0: off)")
        self.band_courses = band_courses
        if not self.extremis_speeds or min(self.extremis_speeds) < 0.0:
            raise ValueError(
                f"ColregPilot.extremis_speeds={extremis_speeds!r} is invalid: "
                "a non-empty tuple of fractions of the cruise propeller speed, each >= 0"
            )

    @classmethod
    def named(cls, name: str, env, params):
        """The pilot ``name`` of :data:`PILOTS` for ``env``."""
        if name not in PILOTS:
            raise ValueError(f"pilot name={name!r} is invalid: choose one of {tuple(PILOTS)}")
        return cls.for_env(env, params, **PILOTS[name])

    @classmethod
    def for_env(cls, env, params, **kw):
        """The pilot for ``env`` (ego observation with a target list of :data:`PILOT_TARGET_OBS`)."""
        if env.obs_mode != "ego" or env.target_obs not in PILOT_TARGET_OBS:
            raise ValueError(
                "ColregPilot (also PPOConfig.teacher='colreg_pilot') needs env obs_mode='ego' and "
                f"target_obs of {PILOT_TARGET_OBS} "
                f"(here obs_mode={env.obs_mode!r}, target_obs={env.target_obs!r})"
            )
        v = params.vessel
        return cls(
            *pilot_layout(env, params),
            **{
                "cruise_throttle": env.start_rps / float(v.n_max),
                "steering": env.steering,
                "course_range": env.course_range,
                "target_obs": env.target_obs,
                **kw,
            },
        )

    def init_carry(self, n: int) -> PilotCarry:
        z = jnp.zeros((n,), jnp.float32)
        return PilotCarry(z, z, z, z, jnp.zeros((n,), jnp.int32), jnp.zeros((n, self.n_targets), jnp.int32))

    def targets(self, obs):
        """:func:`read_targets` of one observation, without the heading entry."""
        return read_targets(obs, self.offset, self.n_targets, self.block, self.range_max, self.u0)[:5]

    def _one(self, c: PilotCarry, obs):
        yaw = obs[5]  # r L / U0
        psi = c.psi + 0.5 * (c.yaw + yaw) * self.u0 / self.length * self.dt
        seen, rng, p, v_rel, kind = self.targets(obs)
        own = obs[3:5] * self.u0  # (u, v) [m/s], body frame
        foreseen = c.foreseen
        if self.foresight is not None:
            # Encounters foreseen before the env latches them (its classifier reaches
            # range_max): the same classification, in the body frame (it is rotation
            # invariant), out to anticipate_m, latched until the target is past.  A give-way
            # turn then begins early, and a stand-on hold before another target's turn
            # would have to be cut short at its entry (Rule 8: early, substantial action).
            v_ts = v_rel + own
            g = colreg.geometry(jnp.zeros(2), 0.0, own, p, jnp.arctan2(v_ts[:, 1], v_ts[:, 0]), v_ts)
            fresh = jnp.where(seen, colreg.classify(g, self.foresight), colreg.NONE)
            foreseen = jnp.where(seen, colreg.latch(c.foreseen, fresh, colreg.passed(g, c.foreseen)), colreg.NONE)
            kind = jnp.where(kind != colreg.NONE, kind, foreseen)
        # Candidate courses relative to the heading (and speeds, as fractions of the
        # cruise), and each target's CPA under each.
        theta = jnp.linspace(-0.5 * np.pi, 0.5 * np.pi, self.candidates)
        # Speeds: the stand-on band's, then those allowed once action is due (17(b)), unless
        # they are the same (the default: the grid is not computed twice).
        shared = self.extremis_speeds == STAND_ON_SPEEDS
        speed_list = STAND_ON_SPEEDS if shared else STAND_ON_SPEEDS + self.extremis_speeds
        speeds = jnp.asarray(speed_list)
        in_band_speeds = np.arange(len(speed_list)) < len(STAND_ON_SPEEDS)
        extremis_speeds = in_band_speeds if shared else ~in_band_speeds

        def cpa_grid(theta):  # each target's (TCPA, DCPA) [S, C, K] under courses theta [C]
            cos, sin = jnp.cos(theta), jnp.sin(theta)
            own_c = jnp.stack([cos * own[0] - sin * own[1], sin * own[0] + cos * own[1]], -1)  # [C, 2]
            v_c = (v_rel + own)[None, None] - speeds[:, None, None, None] * own_c[None, :, None, :]  # [S, C, K, 2]
            return colreg.cpa_ahead(p, v_c)

        tcpa_c, dcpa_all = cpa_grid(theta)  # [S, C, K]
        dcpa_c, tcpa_1 = dcpa_all[CRUISE], tcpa_c[CRUISE]  # at the present speed
        clear_c = (dcpa_c >= self.clear) | (tcpa_1 <= 0.0)  # [C, K]
        tcpa, dcpa = colreg.cpa_ahead(p, v_rel)
        ahead = seen & (tcpa > 0.0)

        rules_turn = ahead & ((kind == colreg.HEAD_ON) | (kind == colreg.GIVE_WAY))
        must_act = rules_turn | (ahead & (kind == colreg.OVERTAKING))
        stands = ahead & colreg.stands_on(kind)
        risky = dcpa < self.clear
        if self.rule17_first:
            # Rule 17 before Rules 13-16: while a target own ship stands on for is beyond
            # the extremis range, hold course and speed even if another asks to give way
            # (the give-way turn waits until every such target is in extremis or past),
            # unless some target at risk comes within deadline_m.  A give-way turn under
            # way is finished first (until it is min_turn off its origin: readily apparent).
            # A danger is a CPA under emergency_m (clear_m unless set nearer): a target that
            # would pass between it and clear_m does not end the hold (Rule 17(a) binds while
            # the stand-on target is beyond the extremis range; Rule 13 asks only to keep clear).
            danger = dcpa < self.emergency
            emergency = jnp.any(ahead & danger & (rng < self.deadline)) | jnp.any(
                must_act & danger & (rng < self.give_way_deadline)
            )
            apparent = (c.mode != 1) | (jnp.abs(colreg.wrap(psi - c.origin)) >= self.min_turn)
            holding = jnp.any(stands & (rng >= self.extremis)) & ~emergency & apparent
            giving_way = jnp.any(must_act) & ~holding
            # Holding while a target at risk asks for a give-way turn (hold_slow,
            # hold_for_give_way act on it).
            waiting = holding & jnp.any(must_act & risky)
            watch = ahead  # standing on, pass every target ahead widest
        else:
            giving_way = jnp.any(must_act)
            watch = stands
        turning, standing = jnp.any(rules_turn) & giving_way, jnp.any(stands) & ~giving_way
        # The headings the encounters began at (kept while they last).
        gw_origin = jnp.where(giving_way & (c.mode != 1), psi, c.origin)
        so_origin = jnp.where(standing & (c.mode != 2), psi, c.origin)
        origin = jnp.where(giving_way, gw_origin, so_origin)
        course = psi + theta  # [C] absolute (episode frame)
        starboard_of_origin = course - origin
        ok = jnp.all(clear_c | ~must_act[None], -1) & (~turning | (starboard_of_origin >= self.min_turn))
        goal = jnp.arctan2(obs[2], obs[1])
        off_goal = jnp.abs(colreg.wrap(theta - goal))
        worst_clear = jnp.min(jnp.where(must_act[None], dcpa_c, jnp.inf), -1)
        # No allowed course: the most starboard-compatible course with the largest CPA.
        gw_score = jnp.where(ok, -off_goal, -1e3 + jnp.where(~turning | (starboard_of_origin >= 0), worst_clear, -1e6))
        # Standing on: before action is due, the course within the stand-on tolerance and
        # the speed within its band that pass the targets widest (when one would pass
        # closer than clear_m); once it is due (a stand-on target within the extremis
        # range; with rule17_first, none left beyond it, or an emergency), any course at
        # most -extremis_turn to port of the origin, at any of extremis_speeds.
        at_risk = jnp.any(watch & risky)
        if self.rule17_first:
            extremis = standing & ~holding & at_risk
        else:
            extremis = jnp.any(stands & (rng < self.extremis) & risky)
        if self.hold_for_give_way:
            # Holding while a target at risk asks her to give way, the band's course and speed
            # are those that pass that target widest: the stand-on target (whose CPA the band
            # cannot move much) would otherwise set the minimum, and the 4 deg held for a
            # minute moves the pass of a ship she overtakes by metres.
            watch = jnp.where(waiting, must_act, watch)
        so_courses, so_dcpa = course, dcpa_all
        if self.band_courses:
            # The grid's courses are 5 deg apart from the present heading, so the band of
            # hold_deg (4 deg) about the origin holds one or two of them; band_courses more
            # span the band about the origin itself.
            band_theta = colreg.wrap(origin - psi) + jnp.linspace(-self.hold_deg, self.hold_deg, self.band_courses)
            so_courses = jnp.concatenate([course, psi + band_theta])
            so_dcpa = jnp.concatenate([dcpa_all, cpa_grid(band_theta)[1]], axis=1)
        so_clear = jnp.min(jnp.where(watch, so_dcpa, jnp.inf), -1)  # [S, C]
        band = jnp.abs(colreg.wrap(so_courses - origin)) <= self.hold_deg + 1e-6
        allowed = jnp.where(
            extremis,
            (so_courses - origin >= self.extremis_turn)[None] & extremis_speeds[:, None],
            band[None] & in_band_speeds[:, None],
        )
        so_score = jnp.where(allowed, so_clear, -1e6).reshape(-1)
        pick = jnp.argmax(so_score)
        n_so = so_courses.shape[0]
        so_speed, so_course = speeds[pick // n_so], so_courses[pick % n_so]
        act_now = standing & at_risk
        seek = psi + jnp.clip(goal, -self.seek_limit, self.seek_limit)
        if self.seek_clear:
            # Seeking the goal, the course nearest it that passes every target ahead at
            # least clear_m off: a turn back to the goal does not itself create the risk of
            # an encounter that begins inside it (judged from the heading at its entry).
            seek_ok = jnp.all(clear_c | ~ahead[None], -1)
            seek = jnp.where(jnp.any(seek_ok), course[jnp.argmax(jnp.where(seek_ok, -off_goal, -jnp.inf))], seek)
        set_course = jnp.where(
            giving_way,
            course[jnp.argmax(gw_score)],
            jnp.where(standing, jnp.where(at_risk, so_course, origin), seek),
        )
        throttle = self.cruise * jnp.where(act_now, so_speed, 1.0)
        if self.hold_slow:
            # Holding for a stand-on target while another at risk asks her to give way, the
            # slowest speed of the stand-on band: the give-way target (often one she
            # overtakes) is then reached later, so the hold may last until the stand-on
            # target is within the extremis range (Rule 17(a) allows the band's change).
            throttle = jnp.where(waiting, self.cruise * min(STAND_ON_SPEEDS), throttle)
        mode = jnp.where(giving_way, 1, jnp.where(standing, 2, 0))
        if self.steering == "course":  # the set course, from the goal's bearing (psi + goal)
            steer = course_action(set_course - psi, goal, self.course_range)
        else:
            # Holding a stand-on course (Rule 17(a), before action is due), the yaw is damped
            # hold_damping times: an encounter that begins during a turn is judged from the
            # heading at its entry, so the turn under way must stop at once.
            damping = jnp.where(standing & ~extremis, self.hold_damping, YAW_DAMPING)
            steer = jnp.clip(SEEK_GAIN * colreg.wrap(set_course - psi) - damping * yaw, -1.0, 1.0)
        carry = PilotCarry(psi, yaw, set_course, origin, mode.astype(jnp.int32), foreseen.astype(jnp.int32))
        return carry, jnp.stack([throttle, steer])

    def act(self, params, carry: PilotCarry, obs, reset, env_state=None):
        """(carry, action [n, 2]) for observations ``obs`` [n, D]; ``reset`` [n] marks the
        first step of an episode (the heading estimate restarts).  ``params`` and
        ``env_state`` (what a teacher in a rollout is also given) are unused."""
        del params, env_state
        zero = self.init_carry(obs.shape[0])

        def restart(z, c):  # reset [n] against a leaf [n, ...]
            return jnp.where(reset.reshape(reset.shape + (1,) * (c.ndim - 1)), z, c)

        carry = jax.tree.map(restart, zero, carry)
        carry = carry.replace(yaw=jnp.where(reset, obs[:, 5], carry.yaw))  # no turn before the first step
        return jax.vmap(self._one)(carry, obs)
