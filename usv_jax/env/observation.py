"""Observation encodings.

``ego`` (default): body-frame and normalised, size 8 + n_rays (+ n_rays with ray velocity):
  [goal distance / 200 m (clipped at 2), cos and sin of the goal bearing in the body frame,
   u / U0, v / U0, r L / U0, n / n_max, delta / delta_max,
   lidar closeness 1 - d / max_range per ray (0 = nothing within range, 1 = touching),
   optionally the closing speed of what each ray hits / U0 (positive: approaching)].
``paper``: the paper's layout, size 10 + n_rays: [goal x, goal y, boat x, boat y] / 100 m,
  velocity over ground (vx, vy) / U0, the point hit by the shortest ray (x, y) / 100 m and
  that obstacle's velocity / U0 (zeros when nothing is within range), then each ray's
  distance / max_range with -1 where nothing is hit.

Target vessels (traffic families, ego only; ``target_obs``), appended after the above:
one block per target slot, nearest first, zeros for slots with no target within
``range_max`` (an AIS-like list: other ships broadcast position, course and speed):
  ``"ais"``: [seen (1/0), relative position in own body frame (x ahead, y to starboard) /
  range_max, relative velocity over ground in the body frame / U0, cos and sin of the
  target's course minus own heading]; ``"ais_encounter"`` adds the latched COLREG
  encounter type of that target as 5 one-hot entries (head-on, give-way, stand-on,
  overtaking, overtaken; all 0 for none).  From lidar closing speeds alone a feed-forward
  policy cannot tell a target that will cross ahead from one it will pass, nor which
  rule holds; the encounter type is the one the env judges compliance by
  (:mod:`usv_jax.world.colreg`), as a COLREG-aware navigation system would show it.
  ``"ais_encounter_heading"`` adds one more entry: own heading minus her heading at that
  encounter's entry (+ = to starboard) / ``min_alteration`` (15 deg), clipped to [-4, 4],
  0 where no encounter is latched.  Rule 17 asks a stand-on vessel to keep the course she
  had when the encounter began, and Rules 14-16 judge the give-way turn from it: a
  feed-forward policy sees neither her heading over ground nor that course, so it can
  hold a zero turn rate but not correct a drift back (an autopilot's set course is the
  same information).
  ``"ais_encounter_heading_cpa"`` adds three more, what an ARPA radar shows of each target:
  its range / range_max, its time to the closest point of approach / ``TCPA_SCALE`` (60 s)
  clipped to [-1, 1], and the distance at that point / range_max (the range itself once
  the point is behind).  Rule 17's timing (hold on until the range is short and the
  passing distance too small) is a threshold on these, where from position and velocity a
  network has to form the quotient tcpa = -p.v / |v|^2 itself.
  ``"ais_encounter_heading_cpa_extremis"`` adds one more, Rule 17(b)'s switch: 1 where own
  ship stands on for that target (a latched stand-on or overtaken encounter) and its range
  is under ``extremis_range`` (25 m), where the stand-on vessel must act, else 0.  The
  rule asks for a step (hold the course, then turn hard), and from a range entry a smooth
  network bends its course before the step; a step input lets one weight switch it.
"""

from __future__ import annotations

import jax.numpy as jnp

from usv_jax.dynamics.disturbances import world_to_body
from usv_jax.world import colreg

GOAL_SCALE = 200.0
POSITION_SCALE = 100.0
MODES = ("ego", "paper")
TARGET_OBS = (
    "none",
    "ais",
    "ais_encounter",
    "ais_encounter_heading",
    "ais_encounter_heading_cpa",
    "ais_encounter_heading_cpa_extremis",
)
_AIS_FEATURES = 7  # seen, position (2), velocity (2), relative course (2)
_CPA_FEATURES = 3  # range, tcpa, dcpa
TCPA_SCALE = 60.0  # [s] the time to CPA entry's unit; longer times are all "not yet"


def target_block_size(target_obs: str) -> int:
    """Entries per target slot of ``target_obs``."""
    with_types = _AIS_FEATURES + len(colreg.ENCOUNTERS) - 1
    return {
        "none": 0,
        "ais": _AIS_FEATURES,
        "ais_encounter": with_types,
        "ais_encounter_heading": with_types + 1,
        "ais_encounter_heading_cpa": with_types + 1 + _CPA_FEATURES,
        "ais_encounter_heading_cpa_extremis": with_types + 1 + _CPA_FEATURES + 1,
    }[target_obs]


def observation_size(mode: str, n_rays: int, ray_velocity: bool, target_obs: str = "none", n_targets: int = 0) -> int:
    """Length of the observation vector; ``n_targets`` is the number of target slots."""
    if mode == "ego":
        return 8 + n_rays * (2 if ray_velocity else 1) + n_targets * target_block_size(target_obs)
    return 10 + n_rays


def encode_targets(
    target_obs: str,
    vessel_state,
    ground_velocity,
    obstacles,
    encounter,
    range_max,
    design_speed,
    entry_heading=None,
    min_alteration=colreg.ColregParams.min_alteration,
    extremis_range=colreg.ColregParams.extremis_range,
):
    """The target blocks of one boat (float32 [n_targets * block]); see the module docstring.
    ``encounter`` [P] is the env's latched encounter type per polygon slot, ``entry_heading``
    [P] own heading at each one's entry [rad] (read by the ``"ais_encounter_heading..."`` lists
    only), ``min_alteration`` [rad] and ``extremis_range`` [m] the checks' thresholds."""
    s = vessel_state
    centres, heading, velocity, mask = colreg.targets_of(obstacles)
    px, py = centres[:, 0] - s.x, centres[:, 1] - s.y
    distance = jnp.sqrt(px * px + py * py)
    seen = mask & (distance < range_max)
    bx, by = world_to_body(s.psi, px, py)
    vx, vy = world_to_body(s.psi, velocity[:, 0] - ground_velocity[0], velocity[:, 1] - ground_velocity[1])
    course = heading - s.psi
    cols = [seen.astype(jnp.float32), bx / range_max, by / range_max, vx / design_speed, vy / design_speed]
    block = jnp.stack([*cols, jnp.cos(course), jnp.sin(course)], axis=-1)
    if target_obs.startswith("ais_encounter"):
        kinds = jnp.arange(1, len(colreg.ENCOUNTERS))
        block = jnp.concatenate([block, (encounter[:, None] == kinds).astype(jnp.float32)], axis=-1)
    if target_obs.startswith("ais_encounter_heading"):
        if entry_heading is None:
            raise ValueError(
                "entry_heading=None: target_obs='ais_encounter_heading' needs own heading at each "
                "encounter's entry [rad], one per polygon slot (the env's state.encounter_heading)"
            )
        turned = jnp.clip(colreg.wrap(s.psi - entry_heading) / min_alteration, -4.0, 4.0)
        block = jnp.concatenate([block, jnp.where(encounter != colreg.NONE, turned, 0.0)[:, None]], axis=-1)
    if target_obs.startswith("ais_encounter_heading_cpa"):
        tcpa, dcpa = colreg.cpa_ahead(jnp.stack([px, py], axis=-1), velocity - ground_velocity)
        arpa = [distance / range_max, jnp.clip(tcpa / TCPA_SCALE, -1.0, 1.0), dcpa / range_max]
        block = jnp.concatenate([block, jnp.stack(arpa, axis=-1)], axis=-1)
    if target_obs == "ais_encounter_heading_cpa_extremis":
        must_act = colreg.stands_on(encounter) & (distance < extremis_range)
        block = jnp.concatenate([block, must_act.astype(jnp.float32)[:, None]], axis=-1)
    block = jnp.where(seen[:, None], block, 0.0)
    # Nearest first, so that a slot's meaning does not depend on the scenario's order.
    order = jnp.argsort(jnp.where(seen, distance, jnp.inf))
    return block[order].reshape(-1).astype(jnp.float32)


def encode(mode: str, ray_velocity: bool, vessel_state, ground_velocity, goal, reading, vessel, lidar_params):
    """Observation vector (float32) for one boat."""
    s = vessel_state
    U0 = vessel.design_speed
    if mode == "ego":
        dx, dy = goal[0] - s.x, goal[1] - s.y
        bx, by = world_to_body(s.psi, dx, dy)
        dist = jnp.sqrt(dx * dx + dy * dy + 1e-12)
        parts = [
            jnp.stack(
                [
                    jnp.minimum(dist / GOAL_SCALE, 2.0),
                    bx / dist,
                    by / dist,
                    s.u / U0,
                    s.v / U0,
                    s.r * vessel.L / U0,
                    s.n / vessel.n_max,
                    s.delta / vessel.delta_max,
                ]
            ),
            1.0 - reading.distance / lidar_params.max_range,
        ]
        if ray_velocity:
            world = s.psi + reading.angles
            rel_x = reading.obstacle_velocity[:, 0] - ground_velocity[0]
            rel_y = reading.obstacle_velocity[:, 1] - ground_velocity[1]
            closing = -(rel_x * jnp.cos(world) + rel_y * jnp.sin(world))
            parts.append(jnp.where(reading.hit, closing / U0, 0.0))
        return jnp.concatenate(parts).astype(jnp.float32)
    nearest = jnp.argmin(reading.distance)
    any_hit = jnp.any(reading.hit)
    ang = s.psi + reading.angles[nearest]
    hx = s.x + reading.distance[nearest] * jnp.cos(ang)
    hy = s.y + reading.distance[nearest] * jnp.sin(ang)
    hv = reading.obstacle_velocity[nearest]
    head = jnp.stack([goal[0], goal[1], s.x, s.y]) / POSITION_SCALE
    vel = jnp.stack([ground_velocity[0], ground_velocity[1]]) / U0
    obst = jnp.where(any_hit, jnp.stack([hx / POSITION_SCALE, hy / POSITION_SCALE, hv[0] / U0, hv[1] / U0]), 0.0)
    rays = jnp.where(reading.hit, reading.distance / lidar_params.max_range, -1.0)
    return jnp.concatenate([head, vel, obst, rays]).astype(jnp.float32)
