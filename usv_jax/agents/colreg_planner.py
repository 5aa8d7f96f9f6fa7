"""A planning COLREG pilot: it chooses, every control period, a whole manoeuvre for the set
of targets in sight, predicted ahead and judged by the compliance checks themselves.

:class:`usv_jax.agents.colreg_pilot.ColregPilot` decides one course at a time, so it cannot
hold course for a stand-on target *and then* turn in time for a give-way one.  The planner
searches the manoeuvre family of ``experiments/imazu_feasibility.py``
(:mod:`usv_jax.agents.plan_teacher`), widened by a speed change: steer for the goal for
``w`` seconds, then hold a starboard rudder for ``turn_s`` seconds, damp the yaw for
``hold_s`` seconds, with the propeller at cruise or at the plan's ``throttle`` (stopped, or
full astern: Rule 17(b) lets a stand-on vessel in extremis act by her speed too), then
steer for the goal again at cruise (:func:`default_plans`).  Each candidate (``w`` in
``waits``, one of ``plans``, and the candidate that never manoeuvres) is predicted over
``horizon_s`` seconds from lookup tables of own ship's response, sailed once, at
construction, with the env's own MMG model from straight running at the start speed
(:func:`response_tables`), and every target in sight is predicted on its present velocity.
A candidate is judged per target, on the predicted track, by the checks of
:func:`usv_jax.world.colreg.compliance` (the encounter types the env latched, own heading
against each encounter's entry from the ``"ais_encounter_heading"`` target list): the
predicted minimum distance at least ``safe_distance + hard_margin_m`` (else unsafe); for
head-on and give-way a starboard alteration of at least ``min_alteration`` before the
closest approach and no port swing as large; for stand-on and overtaken heading and speed
held until the target is within ``extremis_range`` (also at the crossing of that range,
interpolated between samples: the env checks every control period, and a turn begun just
before the crossing shows there first), and no port turn after it.  The pick
minimises, in this order, the targets passed unsafe (each weighted ``unsafe_weight``, or
``stand_on_unsafe_weight`` for a target own ship stands on for) plus those whose rule is
broken; the metres short of ``safe_distance + margin_m``, summed over targets; and the
mean predicted distance to the goal.  A predicted track ends where it reaches the goal
(``success_radius``, the env's): the episode ends there, and nothing met after it counts.
When the pick starts now (``w`` = 0) and is predicted cleaner than steering for the goal
(fewer targets unsafe or rules broken, or fewer metres short), the planner commits to it
and sails it open-loop to its end, then plans again; otherwise it steers for the goal
(which also holds her course when the goal lies ahead): it never manoeuvres for the goal
distance alone, which the tables predict less well than the env sails it.  Among
candidates equally clean it takes the one that keeps nearest the goal, so it acts as late
as the margins allow.  With ``defer_breaking`` a pick that still breaks a rule or passes
unsafe is not begun while a later start is predicted no worse: the prediction improves as
the target nears, and a rule broken now cannot be mended (a stand-on vessel that turns
early has broken Rule 17 for good).  The waits are 1 s apart for the first 10 s and 2 s
apart after, so that the last moment before the extremis range can be found.

It reads only the observation (ego, with the ``"ais_encounter_heading"`` target list), is
pure and jittable, and has the evaluator's policy interface (``init_carry``, ``act``), so
it is judged by the same checks as a trained policy.  Its prediction knows neither the yaw
rate nor the speed lost in a previous turn (the tables start from straight running) nor
any target manoeuvre; the margins pay for that.  With ``from_present_state`` its tables
start from the state nearest the present one among the end states of a family of turns
(:func:`start_manoeuvres`), so a planner that re-plans mid-turn predicts the rest of it
(the pick of the third tuning round).  It sees a target only from the classifier's range
(120 m), when the encounter is already latched, so it cannot avoid an encounter by
turning before it begins, as ``imazu_feasibility.py``'s foresighted search may.  Its
settings were compared on the validation suites (``colreg_*_val``) alone
(``experiments/colreg_planner_tune.py``).
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from usv_jax.agents.colreg_pilot import pilot_layout, read_targets
from usv_jax.agents.plan_teacher import seek_and_damp
from usv_jax.dynamics.actuators import course_error_for
from usv_jax.dynamics.disturbances import Disturbance
from usv_jax.dynamics.integrate import VesselState, vessel_step
from usv_jax.env.observation import GOAL_SCALE, observation_size, target_block_size
from usv_jax.env.usv_env import COURSE_RANGE, STEERING, course_action
from usv_jax.world import colreg

_DEG = np.pi / 180.0
# Target lists the planner reads: it needs own heading against each encounter's entry; the
# CPA entries of "ais_encounter_heading_cpa" and the extremis switch it predicts itself.
PLANNER_TARGET_OBS = ("ais_encounter_heading", "ais_encounter_heading_cpa", "ais_encounter_heading_cpa_extremis")
# Goal distances [m] and bearings [deg] the steer-for-the-goal tables are sailed for.
GOAL_DISTANCES = (50.0, 100.0, 150.0, 200.0, 300.0)
# All round: after a turn the goal may lie abaft the beam or astern.
GOAL_BEARINGS = tuple(float(b) for b in range(-170, 181, 10))


def default_plans():
    """(rudder, turn_s [s], hold_s [s], throttle) of the manoeuvres searched:
    imazu_feasibility's starboard turns at the cruise propeller (``throttle`` NaN), and
    turns of up to 16 s with the propeller stopped (0) or full astern (-1), the speed change
    Rule 17(b) also allows a stand-on vessel in extremis."""
    at_cruise = itertools.product((0.3, 0.6, 1.0), (4.0, 8.0, 12.0, 16.0, 24.0), (0.0, 10.0, 20.0), (np.nan,))
    slowing = itertools.product((0.0, 0.6, 1.0), (4.0, 8.0, 16.0), (0.0,), (0.0, -1.0))
    return [tuple(float(v) for v in p) for p in itertools.chain(at_cruise, slowing)]


# Plans with no turn: the yaw damped from now for hold_s, then steering for the goal.
DAMP_FIRST = tuple((0.0, 0.0, hold_s, float("nan")) for hold_s in (5.0, 10.0, 20.0))


def as_plans(plans) -> np.ndarray:
    """``plans`` as float32 [P, 4] of (rudder, turn_s, hold_s, throttle), a missing throttle
    NaN (the cruise propeller)."""
    return np.asarray([tuple(float(v) for v in (*p, np.nan)[:4]) for p in plans], np.float32).reshape(-1, 4)


def start_manoeuvres():
    """(rudder, turn_s [s], damp_s [s], throttle) of the manoeuvres whose end states
    :func:`start_states` tabulates: straight running first, then a hold of either rudder for
    3-16 s, with or without 10 s of yaw damping after it, and 8 or 16 s with the propeller
    stopped (``throttle`` NaN: the cruise propeller)."""
    turns = itertools.product((-1.0, -0.5, 0.5, 1.0), (3.0, 8.0, 16.0), (0.0, 10.0), (np.nan,))
    stopped = ((0.0, 8.0, 0.0, 0.0), (0.0, 16.0, 0.0, 0.0))
    return [(0.0, 0.0, 0.0, np.nan), *turns, *stopped]


def _sail(vessel, dt, substeps, throttle, steps):
    """``sail(start, goal, plan) -> [steps + 1, 9]`` of (x, y, heading, speed, u, v, r, n,
    delta) from ``start`` (u, v, r, n, delta) at the origin heading 0: plan (rudder,
    turn_s, hold_s, throttle) from the start, then steering for ``goal`` (x, y) [m]."""
    calm = Disturbance()

    def sail(start, goal, plan):
        rudder, turn_s, hold_s = plan[0], plan[1], plan[2]
        manoeuvre_throttle = jnp.where(jnp.isnan(plan[3]), throttle, plan[3])

        def body(s, i):
            t = i * dt
            bearing = colreg.wrap(jnp.arctan2(goal[1] - s.y, goal[0] - s.x) - s.psi)
            seek, damp = seek_and_damp(bearing, s.r * vessel.L / vessel.design_speed)
            cmd = jnp.where(t < turn_s, rudder, jnp.where(t < turn_s + hold_s, damp, seek))
            prop = jnp.where(t < turn_s + hold_s, manoeuvre_throttle, throttle)
            nxt = vessel_step(s, jnp.stack([prop, cmd]), vessel, calm, dt, substeps)
            return nxt, jnp.stack([s.x, s.y, s.psi, jnp.hypot(s.u, s.v), s.u, s.v, s.r, s.n, s.delta])

        s0 = VesselState.create(u=start[0], v=start[1], r=start[2], n=start[3], delta=start[4])
        return jax.lax.scan(body, s0, jnp.arange(steps + 1))[1]

    return sail


def state_scale(vessel) -> np.ndarray:
    """The ego observation's scales of (u, v, r, n, delta): U0, U0, U0 / L, n_max, delta_max."""
    v = vessel
    return np.asarray([v.design_speed, v.design_speed, v.design_speed / v.L, v.n_max, v.delta_max], np.float32)


def start_states(vessel, dt, substeps, start_speed, start_rps, manoeuvres) -> np.ndarray:
    """[S, 5] (u, v [m/s], r [rad/s], n [rev/s], delta [rad]) at the end of each of
    ``manoeuvres`` (:func:`start_manoeuvres`' form: the turn, then ``damp_s`` of yaw
    damping), sailed from straight running at ``start_speed`` [m/s] with the propeller at
    ``start_rps`` [rev/s]: the states the response tables start from."""
    m = np.asarray(manoeuvres, np.float32).reshape(-1, 4)
    ends = np.round((m[:, 1] + m[:, 2]) / dt).astype(np.int64)
    sail = jax.jit(jax.vmap(_sail(vessel, dt, substeps, start_rps / float(vessel.n_max), int(ends.max()))))
    start = np.tile(np.asarray([start_speed, 0.0, 0.0, start_rps, 0.0], np.float32), (len(m), 1))
    far_ahead = np.tile(np.asarray([1e6, 0.0], np.float32), (len(m), 1))
    out = np.asarray(sail(jnp.asarray(start), jnp.asarray(far_ahead), jnp.asarray(m)))
    return out[np.arange(len(m)), ends, 4:]


def response_tables(vessel, dt, substeps, start_speed, start_rps, plans, horizon_s, sample_s, starts=None):
    """Own ship's response, from each of ``starts`` ([S, 5] of (u, v, r, n, delta), e.g.
    :func:`start_states`; default: straight running at ``start_speed`` [m/s] with the
    propeller at ``start_rps`` [rev/s]), the propeller at ``start_rps`` after any
    manoeuvre, no disturbance, every ``sample_s`` seconds over ``horizon_s``: ``(seek [S, G,
    B, T, 4], plan [S, G, P, T, 4], seek_state [S, G, B, T, 5])``, the first two of (x ahead,
    y to starboard [m], heading [rad], speed [m/s]) in the start's body frame, the third of
    (u, v, r, n, delta) along the seek tracks.  ``seek``: steering for a goal at distance
    :data:`GOAL_DISTANCES` [g] and bearing :data:`GOAL_BEARINGS` [b]; ``plan``: plan p
    (rudder, turn_s, hold_s, throttle) from the start, then steering for a goal dead ahead at
    ``GOAL_DISTANCES[g]``."""
    every = int(round(sample_s / dt))
    steps = int(round(horizon_s / dt))
    if starts is None:
        starts = np.asarray([[start_speed, 0.0, 0.0, start_rps, 0.0]], np.float32)
    starts = np.asarray(starts, np.float32).reshape(-1, 5)
    many = jax.jit(jax.vmap(_sail(vessel, dt, substeps, start_rps / float(vessel.n_max), steps), in_axes=(None, 0, 0)))
    g = np.asarray(GOAL_DISTANCES, np.float32)
    b = np.asarray(GOAL_BEARINGS, np.float32) * _DEG
    gg, bb = np.meshgrid(g, b, indexing="ij")
    goals = np.stack([gg * np.cos(bb), gg * np.sin(bb)], -1).reshape(-1, 2)
    p = as_plans(plans)
    goals_ahead = np.repeat(np.stack([g, 0.0 * g], -1), len(p), 0)
    seek, plan = [], []
    for start in starts:  # one start at a time: [G * P, steps + 1, 9] is the largest array
        seek.append(np.asarray(many(jnp.asarray(start), jnp.asarray(goals), jnp.zeros((len(goals), 4)))[:, ::every]))
        plan.append(
            np.asarray(
                many(jnp.asarray(start), jnp.asarray(goals_ahead), jnp.asarray(np.tile(p, (len(g), 1))))[:, ::every, :4]
            )
        )
    seek = np.stack(seek).reshape(len(starts), len(g), len(b), -1, 9)
    plan = np.stack(plan).reshape(len(starts), len(g), len(p), -1, 4)
    return seek[..., :4], plan, seek[..., 4:]


@struct.dataclass
class PlannerCarry:
    mode: jax.Array  # [n] int32: 0 planning (steering for the goal), 1 sailing a committed plan
    t: jax.Array  # [n] time since the committed plan began [s]
    plan: jax.Array  # [n, 4] the committed plan's (rudder, turn_s [s], hold_s [s], throttle)


class ColregPlanner:
    """See the module docstring.  ``n_rays``, ``ray_velocity`` and ``n_targets`` give the
    observation layout, ``range_max`` [m] and ``design_speed`` [m/s] its scales, ``length``
    [m] the hull's, ``dt`` the control period [s], ``colreg_params`` the checks' thresholds,
    ``seek_table`` and ``plan_table`` :func:`response_tables`' output for ``plans``
    (``[S, ...]``, one per start state; with S > 1, ``start_features`` [S, 5] are the start
    states in the observation's units, ego entries 3-7: u / U0, v / U0, r L / U0, n / n_max,
    delta / delta_max, and ``seek_features`` [S, G, B, T, 5] the same along the seek
    tracks: the tables of the start nearest the present state are used, and a plan begun
    after a wait uses those of the start nearest where the wait leaves her),
    ``waits`` the start times searched [s] (multiples of ``sample_s``), ``success_radius``
    [m] the env's goal radius (0: a predicted track never ends at the goal).  ``commit=False``
    plans afresh every step and sails only the first command of its pick (a receding
    horizon: its action is then a function of the observation alone, as a DAgger expert's
    must be; its tables still start from straight running).  ``steering="course"`` gives
    each rudder command as the set course (the action's second entry of an env with
    ``USVEnv(steering="course")``, relative to the goal's bearing) that the env's autopilot
    turns into that same rudder (:func:`usv_jax.dynamics.actuators.course_error_for`),
    read from the observation's goal bearing and yaw rate, so it sails such an env as it
    sails a rudder-steering one, but where the course lies farther from the goal's bearing
    than the course action's range (``USVEnv(course_range_deg=...)``, ``course_range``
    [rad]: there the autopilot's rudder differs), and its labels are set courses, which a
    student holds as a constant action."""

    def __init__(
        self,
        n_rays,
        ray_velocity,
        n_targets,
        range_max,
        design_speed,
        length,
        dt,
        colreg_params,
        seek_table,
        plan_table,
        plans,
        sample_s,
        waits,
        margin_m: float = 5.0,
        hard_margin_m: float = 0.0,
        unsafe_weight: float = 2.0,
        stand_on_unsafe_weight: float | None = None,
        cruise_throttle: float = 1.0,
        success_radius: float = 0.0,
        defer_breaking: bool = True,
        commit: bool = True,
        start_features=None,
        seek_features=None,
        steering: str = "rudder",
        course_range: float = COURSE_RANGE,
        target_obs: str = "ais_encounter_heading",
    ):
        if target_obs not in PLANNER_TARGET_OBS:
            raise ValueError(f"ColregPlanner.target_obs={target_obs!r} is invalid: choose one of {PLANNER_TARGET_OBS}")
        self.offset = observation_size("ego", n_rays, ray_velocity)  # where the target list starts
        self.n_targets = n_targets
        self.block = target_block_size(target_obs)
        self.range_max, self.u0, self.length, self.dt = float(range_max), float(design_speed), float(length), float(dt)
        self.cp = colreg_params
        self.seek, self.table = jnp.asarray(seek_table), jnp.asarray(plan_table)
        self.plans = jnp.asarray(as_plans(plans))
        self.sample_s = float(sample_s)
        w = np.asarray(waits, np.float64) / self.sample_s
        if w.size == 0 or np.any(np.abs(w - np.round(w)) > 1e-6) or w.min() < 0 or w.max() >= self.seek.shape[3]:
            raise ValueError(
                f"ColregPlanner.waits={tuple(waits)!r} is invalid: start times [s], multiples of "
                f"sample_s={self.sample_s:g} within the horizon"
            )
        self.wait_idx = np.round(w).astype(np.int32)
        n_starts = self.seek.shape[0]
        if n_starts == 1:
            self.start_features = np.zeros((1, 5), np.float32)
            self.after_wait = np.zeros((1, *self.seek.shape[1:3], len(self.wait_idx)), np.int32)
        elif start_features is None or seek_features is None:
            raise ValueError(
                f"ColregPlanner.start_features and seek_features are required with tables from "
                f"{n_starts} start states (here start_features={start_features!r})"
            )
        else:
            # The start nearest each wait's end state, per (start, goal distance, bearing, wait).
            self.start_features = np.asarray(start_features, np.float32).reshape(n_starts, 5)
            ends = np.asarray(seek_features, np.float32)[:, :, :, self.wait_idx]  # [S, G, B, W, 5]
            gap = np.linalg.norm(ends[..., None, :] - self.start_features, axis=-1)
            self.after_wait = np.argmin(gap, -1).astype(np.int32)
        if not margin_m >= 0.0:
            raise ValueError(f"ColregPlanner.margin_m={margin_m!r} is invalid: metres >= 0 beyond the safe distance")
        if not 0.0 <= hard_margin_m <= margin_m:
            raise ValueError(
                f"ColregPlanner.hard_margin_m={hard_margin_m!r} is invalid: metres in [0, margin_m={margin_m!r}]"
            )
        self.margin, self.hard_margin, self.cruise = float(margin_m), float(hard_margin_m), float(cruise_throttle)
        self.unsafe_weight = float(unsafe_weight)
        self.success_radius = float(success_radius)
        self.defer_breaking = bool(defer_breaking)
        self.commit = bool(commit)
        if steering not in STEERING:
            raise ValueError(f"ColregPlanner.steering={steering!r} is invalid: choose one of {STEERING}")
        self.steering = steering
        self.course_range = float(course_range)  # the env's set course of the action +1 [rad]
        self.stand_on_unsafe_weight = (
            self.unsafe_weight if stand_on_unsafe_weight is None else float(stand_on_unsafe_weight)
        )

    @classmethod
    def for_env(
        cls,
        env,
        params,
        plans=None,
        waits=tuple(float(w) for w in (*range(0, 10), *range(10, 61, 2))),
        horizon_s: float = 100.0,
        sample_s: float = 1.0,
        from_present_state: bool = False,
        damp_first: bool = False,
        start_family=None,
        **kw,
    ):
        """The planner for ``env`` (ego observation with the ``"ais_encounter_heading"``
        target list, under way at the start; with ``steering="course"`` its actions are set
        courses, the tables still sailed by the rudder).  ``from_present_state``:
        response tables from each of :func:`start_manoeuvres`' end states, the nearest to
        the present one used (else from straight running alone; ``start_family`` replaces
        that family, its first entry straight running).  ``damp_first`` adds
        the plans that damp the yaw from now for 5, 10 or 20 s, then steer for the goal
        (:data:`DAMP_FIRST`): a planner that plans afresh mid-turn can then end the turn
        and hold her heading, where every other plan begins with a rudder held."""
        if env.obs_mode != "ego" or env.target_obs not in PLANNER_TARGET_OBS:
            raise ValueError(
                f"ColregPlanner needs env obs_mode='ego' and target_obs of {PLANNER_TARGET_OBS} "
                f"(here obs_mode={env.obs_mode!r}, target_obs={env.target_obs!r})"
            )
        if env.start_speed <= 0.0:
            raise ValueError("ColregPlanner needs env start_speed > 0 (its tables start under way)")
        plans = default_plans() if plans is None else plans
        if damp_first:
            plans = [*plans, *DAMP_FIRST]
        v = params.vessel
        starts = None
        if from_present_state:
            family = start_manoeuvres() if start_family is None else start_family
            starts = start_states(v, params.dt, params.substeps, env.start_speed, env.start_rps, family)
        seek, table, seek_state = response_tables(
            v, params.dt, params.substeps, env.start_speed, env.start_rps, plans, horizon_s, sample_s, starts
        )
        if starts is not None:
            scale = state_scale(v)
            kw = {"start_features": starts / scale, "seek_features": seek_state / scale, **kw}
        return cls(
            *pilot_layout(env, params),
            env.colreg_params,
            seek,
            table,
            plans,
            sample_s,
            waits,
            **{
                "cruise_throttle": env.start_rps / float(v.n_max),
                "success_radius": float(params.success_radius),
                "steering": env.steering,
                "course_range": env.course_range,
                "target_obs": env.target_obs,
                **kw,
            },
        )

    def init_carry(self, n: int) -> PlannerCarry:
        return PlannerCarry(jnp.zeros((n,), jnp.int32), jnp.zeros((n,), jnp.float32), jnp.zeros((n, 4), jnp.float32))

    def candidates(self, obs):
        """Own ship's predicted track per candidate, ``[C, T, 4]`` (x, y [m], heading [rad],
        speed [m/s], body frame of now): every (wait, plan) pair, wait-major, then the
        candidate that never manoeuvres; and the goal (x, y) [m] in the same frame."""
        dist = obs[0] * GOAL_SCALE
        bearing = jnp.arctan2(obs[2], obs[1])
        gi = jnp.argmin(jnp.abs(dist - jnp.asarray(GOAL_DISTANCES)))
        bi = jnp.argmin(jnp.abs(colreg.wrap(bearing - jnp.asarray(GOAL_BEARINGS) * _DEG)))
        si = jnp.argmin(jnp.sum(jnp.square(obs[3:8] - self.start_features), -1))
        seek = self.seek[si, gi, bi]  # [T, 4]
        table = self.table[jnp.asarray(self.after_wait)[si, gi, bi], gi]  # [W, P, T, 4]: from where each wait ends
        n_t = seek.shape[0]
        tau = np.arange(n_t)
        after = tau[None, :] - self.wait_idx[:, None]  # [W, T] samples since the plan began
        pose = seek[self.wait_idx]  # [W, 4] where each wait leaves her
        pl = jnp.swapaxes(jax.vmap(lambda tw, aw: tw[:, aw])(table, np.clip(after, 0, None)), 0, 1)  # [P, W, T, 4]
        c, s = jnp.cos(pose[:, 2])[None, :, None], jnp.sin(pose[:, 2])[None, :, None]
        x = pose[None, :, None, 0] + c * pl[..., 0] - s * pl[..., 1]
        y = pose[None, :, None, 1] + s * pl[..., 0] + c * pl[..., 1]
        composed = jnp.stack([x, y, pose[None, :, None, 2] + pl[..., 2], pl[..., 3]], -1)
        track = jnp.where((after < 0)[None, :, :, None], seek[None, None], composed)  # [P, W, T, 4]
        track = jnp.swapaxes(track, 0, 1).reshape(-1, n_t, 4)
        return jnp.concatenate([track, seek[None]], 0), dist * jnp.stack([jnp.cos(bearing), jnp.sin(bearing)])

    def score(self, obs):
        """Per candidate of :meth:`candidates`: (targets unsafe, weighted, targets whose rule is broken,
        metres short of the safe distance summed over targets, mean distance to the goal [m])."""
        track, goal = self.candidates(obs)
        cp = self.cp
        seen, _, p, v_rel, kind, turned = read_targets(
            obs, self.offset, self.n_targets, self.block, self.range_max, self.u0
        )
        turned = turned * cp.min_alteration
        own_v = obs[3:5] * self.u0
        t = jnp.arange(track.shape[1]) * self.sample_s
        tgt = p[:, None, :] + (v_rel + own_v)[:, None, :] * t[None, :, None]  # [K, T, 2]
        rel = tgt[None] - track[:, None, :, :2]  # [C, K, T, 2]
        # The episode ends at the goal: nothing after a track's arrival counts (the tables
        # would otherwise circle the goal and meet targets that will never be met).
        goal_d = jnp.linalg.norm(goal[None, None] - track[..., :2], axis=-1)  # [C, T]
        live = jnp.cumsum(goal_d <= self.success_radius, -1) == 0
        d = jnp.where(live[:, None], jnp.linalg.norm(rel, axis=-1), jnp.inf)  # [C, K, T]
        cpa = jnp.argmin(d, -1)  # [C, K]
        d_min = jnp.min(d, -1)
        idx = jnp.arange(d.shape[-1])
        to_cpa = idx[None, None] <= cpa[..., None]  # [C, K, T]
        h = turned[None, :, None] + track[:, None, :, 2]  # heading against each entry [C, K, T]
        big = cp.min_alteration
        # Head-on and give-way: the first apparent change is to starboard, no port swing.
        apparent = (jnp.abs(h) >= big) & to_cpa
        first = jnp.argmax(apparent, -1)
        h_first = jnp.take_along_axis(h, first[..., None], -1)[..., 0]
        give_way_ok = jnp.any(apparent, -1) & (h_first > 0) & ~jnp.any((h <= -big) & to_cpa, -1)
        # Stand-on and overtaken: course and speed held until extremis, then no port turn.
        free = (d < cp.extremis_range) & to_cpa
        reach = jnp.any(free, -1)
        end = jnp.where(reach, jnp.argmax(free, -1), cpa + 1)
        held = idx[None, None] < end[..., None]
        speed = track[:, None, :, 3] / jnp.maximum(self.seek[0, 0, 0, 0, 3], 1e-6)  # start 0: straight running
        kept = ~jnp.any(held & ((jnp.abs(h) > cp.stand_on_tolerance) | (jnp.abs(speed - 1.0) > cp.speed_tolerance)), -1)
        # ... and at the moment the range crosses the extremis range, between two samples
        # (the env checks every control period: a turn begun just before the crossing shows
        # there first), linearly interpolated.
        e0 = jnp.maximum(end - 1, 0)[..., None]
        d0, d1 = jnp.take_along_axis(d, e0, -1)[..., 0], jnp.take_along_axis(d, e0 + 1, -1)[..., 0]
        h0, h1 = jnp.take_along_axis(h, e0, -1)[..., 0], jnp.take_along_axis(h, e0 + 1, -1)[..., 0]
        frac = jnp.clip((d0 - cp.extremis_range) / jnp.maximum(d0 - d1, 1e-6), 0.0, 1.0)
        kept = kept & ~(reach & (end > 0) & (jnp.abs(h0 + frac * (h1 - h0)) > cp.stand_on_tolerance))
        late_port = jnp.any(~held & to_cpa & (h <= -big), -1)
        stand_on_ok = kept & ~((kind == colreg.STAND_ON)[None] & late_port)
        rule_ok = jnp.where(
            ((kind == colreg.HEAD_ON) | (kind == colreg.GIVE_WAY))[None],
            give_way_ok,
            jnp.where(colreg.stands_on(kind)[None], stand_on_ok, True),
        )
        need = cp.safe_distance + self.margin
        weight = jnp.where(kind == colreg.STAND_ON, self.stand_on_unsafe_weight, self.unsafe_weight)
        unsafe = jnp.sum(weight * (seen[None] & (d_min < cp.safe_distance + self.hard_margin)), -1)
        broken = jnp.sum(seen[None] & (kind != colreg.NONE)[None] & ~rule_ok, -1)
        short = jnp.sum(jnp.where(seen[None], jnp.maximum(need - d_min, 0.0), 0.0), -1)
        to_goal = jnp.mean(jnp.where(live, goal_d, 0.0), -1)
        return unsafe, broken, short, to_goal

    def pick(self, obs):
        """(index of the candidate chosen, whether it starts now: a manoeuvre is begun only
        when it is predicted cleaner than steering for the goal, never for the goal
        distance alone, which the tables predict less well than the env sails it)."""
        unsafe, broken, short, to_goal = self.score(obs)
        penalty = 1e6 * (unsafe + broken) + 1e2 * short
        best = jnp.argmin(penalty + to_goal / 1e3)
        # Candidates are wait-major: the first len(plans) start at waits[0].
        n_now = self.plans.shape[0]
        now = (best < n_now) & bool(self.wait_idx[0] == 0) & (penalty[best] < penalty[-1])
        if self.defer_breaking:
            # A pick that breaks a rule or passes unsafe waits while a later start is
            # predicted no worse: the prediction is better nearer the target, and a rule
            # broken now cannot be mended later.
            core = unsafe + broken
            later = jnp.min(core[n_now:])
            now = now & ((core[best] == 0) | (later > core[best]))
        return best, now

    def _one(self, c: PlannerCarry, obs):
        if not self.commit:  # receding horizon: every step plans afresh from the state
            c = PlannerCarry(jnp.zeros_like(c.mode), jnp.zeros_like(c.t), c.plan)
        best, now = self.pick(obs)
        plan = self.plans[best % self.plans.shape[0]]
        commit = (c.mode == 0) & now
        mode = jnp.where(commit, 1, c.mode)
        t = jnp.where(commit, 0.0, c.t)
        plan = jnp.where(commit, plan, c.plan)
        rudder, turn_s, hold_s = plan[0], plan[1], plan[2]
        prop = jnp.where(jnp.isnan(plan[3]), self.cruise, plan[3])
        bearing = jnp.arctan2(obs[2], obs[1])  # the goal's, in the body frame (+ = starboard)
        seek, damp = seek_and_damp(bearing, obs[5])  # obs[5]: r L / U0
        sailing = (mode == 1) & (t < turn_s + hold_s)
        cmd = jnp.where(sailing & (t < turn_s), rudder, jnp.where(sailing, damp, seek))
        if self.steering == "course":  # static: the set course that the env's autopilot turns into cmd
            cmd = course_action(course_error_for(cmd, obs[5]), bearing, self.course_range)
        nxt = PlannerCarry(jnp.where(sailing, 1, 0).astype(jnp.int32), jnp.where(sailing, t + self.dt, 0.0), plan)
        return nxt, jnp.stack([jnp.where(sailing, prop, self.cruise).astype(jnp.float32), cmd])

    def act(self, params, carry: PlannerCarry, obs, reset, env_state=None):
        """(carry, action [n, 2]) for observations ``obs`` [n, D]; ``reset`` [n] marks the
        first step of an episode.  ``params`` and ``env_state`` are unused."""
        del params, env_state
        zero = self.init_carry(obs.shape[0])
        carry = jax.tree.map(lambda z, x: jnp.where(reset.reshape((-1,) + (1,) * (x.ndim - 1)), z, x), zero, carry)
        return jax.vmap(self._one)(carry, obs)
