"""USVEnv: a gymnax-1.0-style, pure, ``jit``/``vmap``-able obstacle-avoidance environment.

API (gymnax 1.0 style)::

    env = USVEnv("paper_complex")
    params = env.default_params
    obs, state = env.reset(key, params)
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)

- ``action`` in [-1, 1]^2: propeller command (+1 full ahead, -1 full astern) and rudder
  command (+1 hard to starboard); the actuators follow with their rate limits.
- ``terminated``: goal reached (within ``success_radius``), hull contact, or leaving the
  area (and, with ``end_on_violation``, a broken COLREG rule).  ``truncated``: the time
  limit ``max_steps`` was reached without termination.
- Auto-reset inside ``step``: when an episode ends the returned ``obs`` and ``state``
  belong to a fresh episode, and ``info["final_obs"]`` holds the observation of the
  state the episode ended in (bootstrap from it on truncation).
- ``info``: ``success``, ``collision``, ``out_of_area``, ``reward_terms`` (every term of
  :mod:`usv_jax.env.reward`, unweighted), ``final_obs``, and the episode's running
  ``episode_return``, ``episode_length`` (steps), ``path_length`` [m] and
  ``straight_line`` [m] (start to goal) as of this step; with ``end_on_violation``,
  ``violation``: the episode ended at this step on a broken rule (training metrics then
  have a ``violation`` column, the share of episodes that ended so).

Design choices:
- Resets are cheap: scenarios come from a pool generated once per env (host side, feasible
  by check), and the lidar reading at each pool start is precomputed, so an auto-reset is a
  gather, not a scenario generation or a second lidar scan.  That is why the lidar's
  ``n_rays``, ``fov_deg`` and ``max_range`` are fixed when the env is built (constructor
  arguments) rather than ``EnvParams`` leaves.
- Everything else numeric is an ``EnvParams`` leaf: vessel coefficients, disturbances
  (so each boat can get its own current and wind by ``vmap`` over params), reward weights,
  time step, time limit, success radius and obstacle drift.
- Episodes of the obstacle families start at rest (propeller stopped, rudder amidships) at
  the pool's start pose, as in the paper.  Episodes with target vessels start under way
  (``start_speed``): the encounters are timed for own ship at its design speed, and a ship
  that first has to accelerate from rest meets every target later than planned, and
  cannot "keep course and speed" (Rule 17) while it is still gathering way.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from usv_jax import _validation as V
from usv_jax.dynamics import presets
from usv_jax.dynamics.actuators import course_rudder
from usv_jax.dynamics.disturbances import Disturbance
from usv_jax.dynamics.integrate import VesselState, vessel_step
from usv_jax.dynamics.maneuvers import self_propulsion_rps
from usv_jax.dynamics.mmg import MMGParams
from usv_jax.env import observation as obs_lib
from usv_jax.env.batch import BatchAPI
from usv_jax.env.reward import RewardParams, reward_terms, total_reward
from usv_jax.sensors import lidar
from usv_jax.world import colreg
from usv_jax.world import scenarios as scn
from usv_jax.world.obstacles import Obstacles, hull_clearance, move_obstacles, stack_obstacles

DEFAULT_MAX_RANGE = 50.0  # lidar range of the obstacle families [m] (the paper's)
STEERING = ("rudder", "course")  # what the action's second entry commands (USVEnv steering)
COURSE_RANGE = 0.5 * np.pi  # the default set course of action +1 (steering "course"), from the goal bearing [rad]


def course_action(course_error, goal_bearing, course_range=COURSE_RANGE):
    """The action entry (steering ``"course"``, in [-1, 1]) that sets the course
    ``course_error`` [rad] off the present heading, given the goal's bearing from it
    ``goal_bearing`` [rad] (both + = starboard) and the env's ``course_range`` [rad]; a
    course farther off the goal than the range is clipped to it.  The inverse of what
    :meth:`USVEnv.step` does with that entry, for pilots that steer such an env."""
    return jnp.clip(colreg.wrap(course_error - goal_bearing) / course_range, -1.0, 1.0)


_OWNER = "EnvParams"


@struct.dataclass
class EnvParams:
    """Numeric environment parameters (all leaves but ``substeps``)."""

    vessel: MMGParams = dataclasses.field(default_factory=presets.small_usv)
    disturbance: Disturbance = dataclasses.field(default_factory=Disturbance)
    reward: RewardParams = dataclasses.field(default_factory=RewardParams)
    dt: float = 0.5  # control period [s]
    max_steps: int = 400  # time limit [steps]
    success_radius: float = 8.0  # [m]
    drift_sigma: float = 0.05  # random-walk intensity of drifting floats [m/s^1.5]
    drift_max_speed: float = 0.3  # [m/s]
    drift_radius: float = 8.0  # [m]
    substeps: int = struct.field(pytree_node=False, default=2)  # RK4 steps per control period

    def __post_init__(self):
        V.positive(_OWNER, "dt", self.dt)
        V.positive(_OWNER, "max_steps", self.max_steps)
        V.positive(_OWNER, "success_radius", self.success_radius)
        for name in ("drift_sigma", "drift_max_speed", "drift_radius"):
            V.non_negative(_OWNER, name, getattr(self, name))
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"{_OWNER}.substeps={self.substeps!r} is invalid: must be an integer >= 1")


@struct.dataclass
class EnvState:
    vessel: VesselState
    obstacles: Obstacles
    drift_offset: jax.Array  # [C, 2] random-walk displacement of drifting floats [m]
    drift_velocity: jax.Array  # [C, 2] [m/s]
    goal: jax.Array  # [2]
    start: jax.Array  # [3]
    area: jax.Array  # [4] x_min, x_max, y_min, y_max
    goal_distance: jax.Array  # [] m
    step: jax.Array  # [] int32
    episode_return: jax.Array  # []
    path_length: jax.Array  # [] m
    scenario_index: jax.Array  # [] int32, index into the env's pool
    current: jax.Array  # [2] this episode's unobserved current (x, y) [m/s], on top of params'
    blackout_left: jax.Array  # [] int32 steps of lidar blackout still to come
    encounter: jax.Array  # [P] int32 latched COLREG encounter type per polygon slot (traffic only)
    encounter_heading: jax.Array  # [P] own heading at each latched encounter's entry [rad]
    encounter_speed: jax.Array  # [P] own speed through the water at each latched encounter's entry [m/s]
    # [P] bool each: each latched encounter's compliance so far (colreg.update_verdicts):
    # a rule broken; an apparent starboard alteration made; the extremis range reached.
    encounter_broken: jax.Array
    encounter_turned: jax.Array
    encounter_extremis: jax.Array


@dataclasses.dataclass(frozen=True)
class Box:
    low: float
    high: float
    shape: tuple
    dtype: type = jnp.float32


@functools.partial(jax.jit, static_argnames="params")
def _scan_pool(poses, pool: Obstacles, params: lidar.LidarParams) -> lidar.LidarReading:
    """The lidar reading at each pool scenario's start. One program for every env of the
    same shapes and lidar: a jit made in the constructor would compile again for each env
    (about 1 s on a 2-core CPU)."""
    return jax.vmap(lambda pose, o: lidar.scan(pose, o, params))(poses, pool)


class USVEnv(BatchAPI):
    """USV obstacle-avoidance environment over a pool of scenarios of one family.

    Args:
        scenario: family name (``open_water``, ``paper_simple``, ``paper_complex``,
            ``random``, ``random_low|medium|high``).
        vessel: preset name or ``MMGParams`` used by ``default_params``.
        pool_size: number of training scenarios (seeds ``pool_seed * pool_size + i``).
        scenario_seeds: explicit seeds instead (e.g. ``EVAL_SUITES[...]``).
        obs_mode: ``"ego"`` (default) or ``"paper"``; see :mod:`usv_jax.env.observation`.
        ray_velocity: add each ray's closing speed to the ego observation.
        target_obs: ``"none"`` (default), ``"ais"``, ``"ais_encounter"``,
            ``"ais_encounter_heading"``, ``"ais_encounter_heading_cpa"`` or
            ``"ais_encounter_heading_cpa_extremis"``: the traffic families' target vessels
            as a list in the ego observation (relative position, velocity and course; with
            the latched COLREG encounter type; with own heading change since that
            encounter's entry; with range, TCPA and DCPA; and with Rule 17(b)'s switch), see
            :mod:`usv_jax.env.observation`.
        target_range: how far [m] the target list reaches (an AIS receiver's range), and
            its position scale.  None (default): the classifier's encounter range
            (``ColregParams.range_max``, 120 m), so a target is listed once its encounter
            can begin; a longer range shows it before, when own ship is still free to
            manoeuvre so that no encounter arises (Rules 8 and 16: early action).
        target_yield: probability that a target vessel the rules ask to manoeuvre makes
            her own avoiding manoeuvre (a head-on target and one overtaking own ship
            alter course, a give-way target passes astern; see
            :func:`usv_jax.world.scenarios.scenario_obstacles`), drawn per target and
            scenario; 0 (default): every target keeps course and speed.  Traffic families
            only; the held-out suites of ``EnvConfig.make_eval`` always use 0 (the case
            that Rule 17 leaves to own ship).
        end_on_violation: a training device for the traffic families: an episode ends, as a
            failure with the collision penalty, at the step own ship breaks a rule of an
            encounter (the online checks of :func:`usv_jax.world.colreg.update_verdicts`:
            passing closer than the safe distance, a port turn in a head-on or give-way
            encounter, a stand-on course or speed not held beyond the extremis range, a
            port turn in extremis).  ``info["violation"]`` marks those ends.  The rules
            become constraints that no return can trade away (Constraints as
            Terminations, Chane-Sane et al. 2024, CoRL), where a penalty per step leaves an
            early turn away, safe and cheap, as the easy optimum.  False (default): a
            broken rule is only counted; the held-out suites of ``EnvConfig.make_eval``
            always use False, so that they judge a whole episode.
        n_rays, fov_deg, max_range: lidar (180 rays over 180 deg).  ``max_range`` [m]
            None (default): 50 m for the obstacle families; for the traffic families the
            COLREG classifier's encounter range (``ColregParams.range_max``, 120 m), so
            that a target is seen when the rules start to apply (at 50 m, most stand-on
            encounters began with the target still out of sight).
        start_speed: own ship's surge speed at the start of an episode [m/s], with the
            propeller at the speed that holds it (``self_propulsion_rps`` of ``vessel``).
            None (default): 0 (at rest) for the obstacle families, the vessel's design
            speed for the traffic families.
        rudder_only: the policy steers and nothing else: the action's propeller command
            (its first entry, still part of the action so that every trainer and exported
            policy works unchanged) is ignored and the propeller holds the speed that keeps
            ``start_speed``, so own ship keeps her speed but for what turning costs her.
            The usual control of COLREG work (Sawada et al. 2021 and the Imazu studies steer
            by rudder at a constant propeller speed): Rule 17's stand-on vessel must keep
            course *and speed*, and a policy with the throttle speeds up to its full-ahead
            speed (2.8 m/s for ``small_usv``).  Needs ``start_speed`` > 0.
        steering: what the action's second entry commands.  ``"rudder"`` (default): the
            rudder angle (+1 = ``delta_max`` to starboard).  ``"course"``: a course to
            steer relative to the bearing of the goal, +1 = ``COURSE_RANGE`` (90 deg) to
            starboard of it, held by a PD autopilot that sets the rudder every control
            period (:func:`usv_jax.dynamics.actuators.course_rudder`).  With the rudder, a
            small steady error of the policy integrates into a heading drift (trained
            policies weave by about 5 deg, Rule 17's whole tolerance); with a set course it
            stays a small, constant course error, and holding the course to the goal is
            the action 0.
        course_range_deg: with ``steering="course"``, the set course of the action +1
            [deg] from the goal's bearing (default 90, ``COURSE_RANGE``; at most 180, where
            every course can be set): a course farther off the goal is clipped to it.
        distance_mode: ``"progress"`` or ``"inverse"`` reward distance term.
        substeps: RK4 sub-steps per control period.
        allow_eval_seeds: permit seeds of the held-out ranges (validation and test suites).
        goal_cue_steps: if set (ego observations only), the 8 non-lidar entries (goal
            distance and bearing, velocities, actuator states) are shown for the first
            ``goal_cue_steps`` steps of an episode and zero afterwards: a task that needs
            memory (the boat's own state is hidden too, so a feed-forward policy cannot
            park the cue in its rudder angle and read it back).
        lidar_noise_std: Gaussian noise [m] added to every ray's distance each step
            (clipped to [0, max_range]); 0 (default) adds none and draws nothing.
        lidar_dropout: probability that a ray returns nothing in a step (reads as a miss
            at ``max_range``), independently per ray and step.  Both corrupt the readings
            of ``step``; the first observation of an episode is clean.
        random_current: (min, max) speed [m/s] of a current drawn per episode, uniform in
            speed and in direction, added to ``params.disturbance``'s and never observed
            (the ego observation's u, v are through the water).  (0, 0): none.  In
            ``reset_to`` (evaluation) it is a fixed function of the scenario's seed.
        lidar_blackout_rate: probability per step that a lidar blackout starts (all rays
            read nothing, as misses at ``max_range``), lasting a uniform number of steps
            in ``lidar_blackout_steps`` (min, max, both included).  0: none.  Together
            with ``random_current`` it makes the partially observable variant in which
            memory should matter.
    """

    action_size = 2

    def __init__(
        self,
        scenario: str = "paper_simple",
        vessel="small_usv",
        *,
        pool_size: int = 64,
        pool_seed: int = 0,
        scenario_seeds=None,
        obs_mode: str = "ego",
        ray_velocity: bool = False,
        target_obs: str = "none",
        target_range: float | None = None,
        target_yield: float = 0.0,
        end_on_violation: bool = False,
        n_rays: int = 180,
        fov_deg: float = 180.0,
        max_range: float | None = None,
        start_speed: float | None = None,
        rudder_only: bool = False,
        steering: str = "rudder",
        course_range_deg: float = 90.0,
        distance_mode: str = "progress",
        substeps: int = 2,
        allow_eval_seeds: bool = False,
        goal_cue_steps: int | None = None,
        lidar_noise_std: float = 0.0,
        lidar_dropout: float = 0.0,
        random_current: tuple = (0.0, 0.0),
        lidar_blackout_rate: float = 0.0,
        lidar_blackout_steps: tuple = (10, 30),
    ):
        scn.family_of(scenario)  # validates the name
        if obs_mode not in obs_lib.MODES:
            raise ValueError(f"obs_mode={obs_mode!r} is invalid: choose one of {obs_lib.MODES}")
        self.vessel = presets.get(vessel) if isinstance(vessel, str) else vessel
        if not isinstance(self.vessel, MMGParams):
            raise ValueError(f"vessel={vessel!r} is invalid: give a preset name or MMGParams")
        if scenario_seeds is None:
            if not isinstance(pool_size, int) or pool_size < 1:
                raise ValueError(f"pool_size={pool_size!r} is invalid: must be an integer >= 1")
            if not isinstance(pool_seed, int) or pool_seed < 0:
                raise ValueError(f"pool_seed={pool_seed!r} is invalid: must be an integer >= 0")
            scenario_seeds = tuple(pool_seed * pool_size + i for i in range(pool_size))
        scenario_seeds = tuple(int(s) for s in scenario_seeds)
        if len(scenario_seeds) == 0:
            raise ValueError("scenario_seeds=() is invalid: give at least one seed")
        if not allow_eval_seeds and max(scenario_seeds) >= scn.VALIDATION_SEED_BASE:
            raise ValueError(
                f"scenario_seeds reach {max(scenario_seeds)}: seeds >= {scn.VALIDATION_SEED_BASE} "
                "are held out for validation and evaluation (pass allow_eval_seeds=True to evaluate)"
            )
        if goal_cue_steps is not None and (
            obs_mode != "ego" or not isinstance(goal_cue_steps, int) or goal_cue_steps < 1
        ):
            raise ValueError(f"goal_cue_steps={goal_cue_steps!r} is invalid: an integer >= 1, with obs_mode='ego'")
        self.goal_cue_steps = goal_cue_steps
        V.non_negative("USVEnv", "lidar_noise_std", lidar_noise_std)
        if not (isinstance(lidar_dropout, (int, float)) and 0.0 <= lidar_dropout < 1.0):
            raise ValueError(f"USVEnv.lidar_dropout={lidar_dropout!r} is invalid: a probability in [0, 1)")
        self.lidar_noise_std, self.lidar_dropout = float(lidar_noise_std), float(lidar_dropout)
        current = tuple(float(c) for c in random_current)
        if len(current) != 2 or not all(np.isfinite(current)) or not 0.0 <= current[0] <= current[1]:
            raise ValueError(
                f"USVEnv.random_current={random_current!r} is invalid: (min, max) speeds [m/s] with 0 <= min <= max"
            )
        self.random_current = current if current[1] > 0.0 else None
        if not (isinstance(lidar_blackout_rate, (int, float)) and 0.0 <= lidar_blackout_rate <= 1.0):
            raise ValueError(f"USVEnv.lidar_blackout_rate={lidar_blackout_rate!r} is invalid: a probability in [0, 1]")
        steps = tuple(lidar_blackout_steps)
        if len(steps) != 2 or not all(float(k) == int(k) for k in steps) or not 1 <= int(steps[0]) <= int(steps[1]):
            raise ValueError(
                f"USVEnv.lidar_blackout_steps={lidar_blackout_steps!r} is invalid: "
                "(min, max) integers with 1 <= min <= max"
            )
        self.lidar_blackout_rate = float(lidar_blackout_rate)
        self.lidar_blackout_steps = (int(steps[0]), int(steps[1]))
        self.scenario = scenario
        self.has_traffic = scenario in scn.TRAFFIC_FAMILIES  # target vessels: COLREG reward terms and metrics
        self.colreg_params = colreg.ColregParams()
        self.scenario_seeds = scenario_seeds
        self.obs_mode = obs_mode
        self.ray_velocity = bool(ray_velocity)
        if target_obs not in obs_lib.TARGET_OBS or (
            target_obs != "none" and (not self.has_traffic or obs_mode != "ego")
        ):
            raise ValueError(
                f"USVEnv.target_obs={target_obs!r} is invalid: one of {obs_lib.TARGET_OBS}, other than 'none' "
                f"only with obs_mode='ego' and a family with target vessels {scn.TRAFFIC_FAMILIES} "
                f"(here obs_mode={obs_mode!r}, scenario={scenario!r})"
            )
        self.target_obs = target_obs
        if target_range is None:
            target_range = self.colreg_params.range_max
        if not (isinstance(target_range, (int, float)) and target_range > 0.0):
            raise ValueError(f"USVEnv.target_range={target_range!r} is invalid: metres > 0, or None")
        self.target_range = float(target_range)
        if not (isinstance(target_yield, (int, float)) and 0.0 <= target_yield <= 1.0) or (
            target_yield > 0.0 and not self.has_traffic
        ):
            raise ValueError(
                f"USVEnv.target_yield={target_yield!r} is invalid: a probability in [0, 1], above 0 only "
                f"for a family with target vessels {scn.TRAFFIC_FAMILIES} (here scenario={scenario!r})"
            )
        self.target_yield = float(target_yield)
        if not isinstance(end_on_violation, bool) or (end_on_violation and not self.has_traffic):
            raise ValueError(
                f"USVEnv.end_on_violation={end_on_violation!r} is invalid: True or False, True only for a "
                f"family with target vessels {scn.TRAFFIC_FAMILIES} (here scenario={scenario!r})"
            )
        self.end_on_violation = end_on_violation
        if max_range is None:
            max_range = self.colreg_params.range_max if self.has_traffic else DEFAULT_MAX_RANGE
        self.lidar = lidar.LidarParams(n_rays=n_rays, fov_deg=float(fov_deg), max_range=float(max_range))
        if start_speed is None:
            start_speed = float(self.vessel.design_speed) if self.has_traffic else 0.0
        if not (isinstance(start_speed, (int, float)) and 0.0 <= start_speed <= 2.0 * float(self.vessel.design_speed)):
            raise ValueError(
                f"USVEnv.start_speed={start_speed!r} is invalid: a surge speed [m/s] in "
                f"[0, {2.0 * float(self.vessel.design_speed):g}] (twice the vessel's design speed)"
            )
        self.start_speed = float(start_speed)
        # Fixed with the constructor's vessel (an EnvParams vessel that differs settles to
        # its own speed within a few seconds): a bisection per reset would cost every step.
        self.start_rps = float(self_propulsion_rps(self.vessel, self.start_speed)) if self.start_speed > 0 else 0.0
        if not isinstance(rudder_only, bool) or (rudder_only and self.start_speed <= 0.0):
            raise ValueError(
                f"USVEnv.rudder_only={rudder_only!r} is invalid: True or False, True only with a "
                f"start_speed above 0 (here start_speed={self.start_speed:g}: a boat at rest would stay there)"
            )
        self.rudder_only = rudder_only
        if steering not in STEERING:
            raise ValueError(f"USVEnv.steering={steering!r} is invalid: choose one of {STEERING}")
        self.steering = steering
        if not 0.0 < course_range_deg <= 180.0:
            raise ValueError(f"USVEnv.course_range_deg={course_range_deg!r} is invalid: degrees in (0, 180]")
        self.course_range = float(np.radians(course_range_deg))  # [rad]
        self._reward_defaults = RewardParams(distance_mode=distance_mode)
        self._substeps = substeps
        EnvParams(substeps=substeps)  # validates substeps early
        self.scenarios = scn.scenario_pool(scenario, scenario_seeds, float(self.vessel.B) / 2)
        self.pool = stack_obstacles([scn.scenario_obstacles(s, self.target_yield) for s in self.scenarios])
        # Host arrays placed as they are (no per-shape conversion programs to compile).
        stacked = lambda field: jax.device_put(np.stack([getattr(s, field) for s in self.scenarios]).astype(np.float32))
        self.pool_start, self.pool_goal, self.pool_area = stacked("start"), stacked("goal"), stacked("area")
        self.pool_seed = jax.device_put(np.asarray(scenario_seeds, np.int32))
        self.pool_reading = _scan_pool(self.pool_start, self.pool, self.lidar)

    # -- spaces and params ---------------------------------------------------------------
    @property
    def num_scenarios(self) -> int:
        return len(self.scenario_seeds)

    @property
    def observation_size(self) -> int:
        return obs_lib.observation_size(
            self.obs_mode, self.lidar.n_rays, self.ray_velocity, self.target_obs, self.pool.n_polygons
        )

    def observation_space(self, params=None) -> Box:
        return Box(-jnp.inf, jnp.inf, (self.observation_size,))

    def action_space(self, params=None) -> Box:
        return Box(-1.0, 1.0, (self.action_size,))

    @property
    def default_params(self) -> EnvParams:
        return EnvParams(vessel=self.vessel, reward=self._reward_defaults, substeps=self._substeps)

    # -- core ----------------------------------------------------------------------------
    def _observe(self, vessel_state, goal, reading, params, obstacles, encounter, entry_heading):
        ground = vessel_state.ground_velocity(params.disturbance)
        obs = obs_lib.encode(
            self.obs_mode, self.ray_velocity, vessel_state, ground, goal, reading, params.vessel, self.lidar
        )
        if self.target_obs == "none":  # static
            return obs
        targets = obs_lib.encode_targets(
            self.target_obs,
            vessel_state,
            jnp.stack(ground),
            obstacles,
            encounter,
            self.target_range,
            params.vessel.design_speed,
            entry_heading,
            self.colreg_params.min_alteration,
            self.colreg_params.extremis_range,
        )
        return jnp.concatenate([obs, targets])

    def _corrupt(self, reading, key):
        k_noise, k_drop = jax.random.split(key)
        n, rng = self.lidar.n_rays, self.lidar.max_range
        distance = jnp.clip(reading.distance + self.lidar_noise_std * jax.random.normal(k_noise, (n,)), 0.0, rng)
        dropped = jax.random.uniform(k_drop, (n,)) < self.lidar_dropout
        return reading.replace(
            distance=jnp.where(dropped | ~reading.hit, rng, distance),
            hit=reading.hit & ~dropped,
            obstacle_velocity=jnp.where(dropped[:, None], 0.0, reading.obstacle_velocity),
        )

    def _draw_current(self, key):
        lo, hi = self.random_current
        k_speed, k_dir = jax.random.split(key)
        speed = jax.random.uniform(k_speed, (), minval=lo, maxval=hi)
        angle = jax.random.uniform(k_dir, (), minval=-jnp.pi, maxval=jnp.pi)
        return speed * jnp.stack([jnp.cos(angle), jnp.sin(angle)])

    def disturbance(self, state: EnvState, params: EnvParams):
        """The disturbance a boat meets: ``params.disturbance`` plus its episode's unobserved
        ``random_current`` (any leading batch axes of ``state``)."""
        dist = params.disturbance
        if self.random_current is None:  # static: the default env adds nothing
            return dist
        return dist.replace(
            current_x=dist.current_x + state.current[..., 0], current_y=dist.current_y + state.current[..., 1]
        )

    def reset(self, key, params: EnvParams | None = None):
        """Start an episode on a pool scenario drawn with ``key``.  Returns (obs, state)."""
        params = self.default_params if params is None else params
        k_idx, k_current = jax.random.split(key)
        idx = jax.random.randint(k_idx if self.random_current else key, (), 0, self.num_scenarios)
        obs, state = self.reset_to(idx, params)
        if self.random_current is not None:
            state = state.replace(current=self._draw_current(k_current))
        return obs, state

    def reset_to(self, index, params: EnvParams | None = None):
        """Start an episode on pool scenario ``index`` (deterministic evaluation).  A concrete
        index outside ``[0, num_scenarios)`` is refused; a traced one is taken modulo
        ``num_scenarios`` (a jitted program cannot raise).  A ``random_current`` is drawn
        from the scenario's seed, so an evaluation suite meets the same currents every time."""
        params = self.default_params if params is None else params
        if not isinstance(index, jax.core.Tracer):
            i = np.asarray(index)
            if i.ndim or not np.issubdtype(i.dtype, np.integer) or not 0 <= int(i) < self.num_scenarios:
                raise ValueError(f"index={index!r} is invalid: a scenario index in [0, {self.num_scenarios})")
        index = jnp.asarray(index, jnp.int32) % self.num_scenarios
        idx = jnp.asarray(index, jnp.int32)
        start = self.pool_start[idx]
        goal = self.pool_goal[idx]
        obstacles = jax.tree.map(lambda a: a[idx], self.pool)
        vs = VesselState.create(x=start[0], y=start[1], psi=start[2], u=self.start_speed, n=self.start_rps)
        reading = jax.tree.map(lambda a: a[idx], self.pool_reading)
        zeros = jnp.zeros_like(obstacles.circle_center)
        d0 = jnp.linalg.norm(goal - start[:2])
        state = EnvState(
            vessel=vs,
            obstacles=obstacles,
            drift_offset=zeros,
            drift_velocity=zeros,
            goal=goal,
            start=start,
            area=self.pool_area[idx],
            goal_distance=d0,
            step=jnp.int32(0),
            episode_return=jnp.float32(0.0),
            path_length=jnp.float32(0.0),
            scenario_index=idx,
            current=jnp.zeros((2,), jnp.float32),
            blackout_left=jnp.int32(0),
            encounter=jnp.zeros(obstacles.poly_mask.shape, jnp.int32),
            encounter_heading=jnp.zeros(obstacles.poly_mask.shape, jnp.float32),
            encounter_speed=jnp.zeros(obstacles.poly_mask.shape, jnp.float32),
            encounter_broken=jnp.zeros(obstacles.poly_mask.shape, bool),
            encounter_turned=jnp.zeros(obstacles.poly_mask.shape, bool),
            encounter_extremis=jnp.zeros(obstacles.poly_mask.shape, bool),
        )
        if self.random_current is not None:
            state = state.replace(current=self._draw_current(jax.random.key(self.pool_seed[idx])))
        return self._observe(vs, goal, reading, params, obstacles, state.encounter, state.encounter_heading), state

    def time_limit(self, params: EnvParams | None = None) -> int | None:
        """``params.max_steps`` when it is a concrete number (``None`` when traced)."""
        params = self.default_params if params is None else params
        try:
            return int(params.max_steps)
        except (TypeError, jax.errors.ConcretizationTypeError):
            return None

    def step(self, key, state: EnvState, action, params: EnvParams | None = None):
        """One control period.  Returns (obs, state, reward, terminated, truncated, info)."""
        params = self.default_params if params is None else params
        k_drift, k_reset = jax.random.split(key)
        p = params.vessel
        dist = self.disturbance(state, params)
        action = jnp.asarray(action, jnp.float32)
        if action.shape != (self.action_size,):
            raise ValueError(
                f"action has shape {action.shape}: expected ({self.action_size},) per boat "
                "(propeller, rudder); use step_batch or vmap for a batch"
            )
        # A non-finite action ends the episode (terminated, info["invalid_action"]) instead of
        # leaving NaN in the state: the boat is stepped with the actuators at rest.
        invalid = ~jnp.all(jnp.isfinite(action))
        action = jnp.where(invalid, 0.0, action)
        if self.rudder_only:  # the command that holds the start speed's propeller revolutions
            action = action.at[0].set(jnp.where(invalid, 0.0, self.start_rps / p.n_max))
        if self.steering == "course":  # static: the autopilot turns a set course into a rudder command
            s0 = state.vessel
            goal_bearing = jnp.arctan2(state.goal[1] - s0.y, state.goal[0] - s0.x)
            course = goal_bearing + self.course_range * jnp.clip(action[1], -1.0, 1.0)
            action = action.at[1].set(course_rudder(colreg.wrap(course - s0.psi), s0.r, p))
        vs = vessel_step(state.vessel, action, p, dist, params.dt, params.substeps)
        obstacles, offset, drift_vel = move_obstacles(
            state.obstacles,
            state.drift_offset,
            state.drift_velocity,
            k_drift,
            params.dt,
            jnp.stack([dist.current_x, dist.current_y]),
            params.drift_sigma,
            params.drift_max_speed,
            params.drift_radius,
            turning=self.target_yield > 0.0,  # static: only yielding targets change course
        )
        pose = jnp.stack([vs.x, vs.y, vs.psi])
        reading = lidar.scan(pose, obstacles, self.lidar)
        if self.lidar_noise_std or self.lidar_dropout:  # static: the clean env draws nothing extra
            k_drift, k_noise = jax.random.split(k_drift)
            reading = self._corrupt(reading, k_noise)
        blackout_left = state.blackout_left
        if self.lidar_blackout_rate:  # static, as above
            k_drift, k_start, k_len = jax.random.split(k_drift, 3)
            lo, hi = self.lidar_blackout_steps
            starts = (blackout_left == 0) & (jax.random.uniform(k_start) < self.lidar_blackout_rate)
            blackout_left = jnp.where(starts, jax.random.randint(k_len, (), lo, hi + 1), blackout_left)
            dark = blackout_left > 0
            reading = reading.replace(
                distance=jnp.where(dark, self.lidar.max_range, reading.distance),
                hit=reading.hit & ~dark,
                obstacle_velocity=jnp.where(dark, 0.0, reading.obstacle_velocity),
            )
            blackout_left = jnp.maximum(blackout_left - 1, 0)
        clearance = hull_clearance(pose, 0.5 * p.L, 0.5 * p.B, obstacles)
        contact = clearance <= 0.0
        a = state.area
        out = (vs.x < a[0]) | (vs.x > a[1]) | (vs.y < a[2]) | (vs.y > a[3])
        dx, dy = state.goal[0] - vs.x, state.goal[1] - vs.y
        goal_distance = jnp.sqrt(dx * dx + dy * dy)
        success = (goal_distance <= params.success_radius) & ~contact
        failure = (contact | out | invalid) & ~success
        terminated = success | failure
        t = state.step + 1
        truncated = ~terminated & (t >= params.max_steps)
        heading_error = jnp.arctan2(dy, dx) - vs.psi
        verdicts = (state.encounter_broken, state.encounter_turned, state.encounter_extremis)
        if self.has_traffic:  # static: scenarios without target vessels compute nothing more
            v_ground = jnp.stack(vs.ground_velocity(dist))
            colreg_terms, encounter, encounter_heading, encounter_speed, verdicts = colreg.reward_terms(
                jnp.stack([vs.x, vs.y]),
                vs.psi,
                jnp.hypot(vs.u, vs.v),  # the speed the compliance checks judge
                v_ground,
                obstacles,
                state.encounter,
                state.encounter_heading,
                state.encounter_speed,
                self.colreg_params,
                params.reward.cpa_distance,
                params.reward.stand_on_cap,
                verdicts,
                terminated | truncated,
            )
            if self.end_on_violation:  # static: a rule broken at this step ends the episode as a failure
                # Any broken verdict is new: an earlier break would have ended the episode.
                violation = jnp.any(verdicts[0]) & ~terminated
                failure, terminated, truncated = failure | violation, terminated | violation, truncated & ~violation
        else:
            colreg_terms = {}
            encounter, encounter_heading, encounter_speed = (
                state.encounter,
                state.encounter_heading,
                state.encounter_speed,
            )
        # After the COLREG verdicts: with end_on_violation they can make this step a failure.
        terms = reward_terms(
            state.goal_distance, goal_distance, clearance, heading_error, vs.u, vs.v, success, failure, params.reward
        )
        terms.update(colreg_terms)
        reward = total_reward(terms, params.reward)
        obs = self._observe(vs, state.goal, reading, params, obstacles, encounter, encounter_heading)
        if self.goal_cue_steps is not None:
            obs = jnp.where((t >= self.goal_cue_steps) & (jnp.arange(obs.shape[0]) < 8), 0.0, obs)
        path_length = state.path_length + jnp.hypot(vs.x - state.vessel.x, vs.y - state.vessel.y)
        episode_return = state.episode_return + reward
        stepped = state.replace(
            vessel=vs,
            obstacles=obstacles,
            drift_offset=offset,
            drift_velocity=drift_vel,
            goal_distance=goal_distance,
            step=t,
            episode_return=episode_return,
            path_length=path_length,
            blackout_left=blackout_left,
            encounter=encounter,
            encounter_heading=encounter_heading,
            encounter_speed=encounter_speed,
            encounter_broken=verdicts[0],
            encounter_turned=verdicts[1],
            encounter_extremis=verdicts[2],
        )
        done = terminated | truncated
        reset_obs, reset_state = self.reset(k_reset, params)
        next_state = jax.tree.map(lambda r, s: jnp.where(done, r, s), reset_state, stepped)
        next_obs = jnp.where(done, reset_obs, obs)
        info = {
            "success": success,
            "collision": contact & ~success,
            "out_of_area": out & ~contact & ~success,
            "reward_terms": terms,
            "final_obs": obs,
            "done": done,
            "episode_return": episode_return,
            "episode_length": t,
            "path_length": path_length,
            "straight_line": jnp.linalg.norm(state.goal - state.start[:2]),
            "scenario_index": state.scenario_index,
            "clearance": clearance,
            "invalid_action": invalid,
        }
        if self.end_on_violation:  # static: the key exists only where a violation can end an episode
            info["violation"] = violation
        return next_obs, next_state, reward, terminated, truncated, info
