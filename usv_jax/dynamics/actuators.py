"""Propeller and rudder actuators: normalised commands, saturation and rate limits."""

from __future__ import annotations

import jax.numpy as jnp

from usv_jax.dynamics.mmg import MMGParams


def command_targets(command, p: MMGParams):
    """Map a normalised command in [-1, 1]^2 to (n_target [rev/s], delta_target [rad]).

    command[0] is the propeller: +1 is ``n_max`` ahead, -1 is ``n_min`` astern (so the
    two sides may have different magnitudes); command[1] is the rudder, +1 is
    ``delta_max`` to starboard.  Commands outside [-1, 1] saturate.
    """
    c = jnp.clip(command, -1.0, 1.0)
    n_target = jnp.where(c[0] >= 0.0, c[0] * p.n_max, -c[0] * p.n_min)
    return n_target, c[1] * p.delta_max


def rate_limited(current, target, rate, dt):
    """Move ``current`` towards ``target`` by at most ``rate * dt``."""
    return current + jnp.clip(target - current, -rate * dt, rate * dt)


def actuator_step(n, delta, command, p: MMGParams, dt):
    """Advance propeller speed and rudder angle by ``dt`` seconds towards the command."""
    n_target, delta_target = command_targets(command, p)
    n_new = jnp.clip(rate_limited(n, n_target, p.n_rate, dt), p.n_min, p.n_max)
    delta_new = jnp.clip(rate_limited(delta, delta_target, p.delta_rate, dt), -p.delta_max, p.delta_max)
    return n_new, delta_new


COURSE_GAIN = 2.0  # full rudder at 0.5 rad (29 deg) of course error
YAW_DAMPING = 1.0  # per unit of the non-dimensional yaw rate r L / U0


def course_rudder(error, r, p: MMGParams):
    """The rudder command in [-1, 1] of a PD course autopilot: ``COURSE_GAIN`` x the
    course error (set course minus heading, wrapped to [-pi, pi) [rad], + = the course
    lies to starboard) minus ``YAW_DAMPING`` x the non-dimensional yaw rate r L / U0
    (``r`` [rad/s]).  The
    scripted goal-seeking plans (``usv_jax.agents.plan_teacher``) steer with the same gains,
    which settle the small USV on a new course without overshoot beyond a few degrees
    (``tests/test_env.py``)."""
    return jnp.clip(COURSE_GAIN * error - YAW_DAMPING * r * p.L / p.design_speed, -1.0, 1.0)


def course_error_for(rudder, yaw):
    """The inverse of :func:`course_rudder`: the course error [rad] (set course minus
    heading) for which the autopilot commands ``rudder`` (in [-1, 1]) at the
    non-dimensional yaw rate ``yaw`` = r L / U0 (at a saturated rudder, the least error that
    saturates it).  A rudder-steering pilot's command so becomes a set course that sails
    the same rudder (``ColregPlanner(steering="course")``)."""
    return (rudder + YAW_DAMPING * yaw) / COURSE_GAIN
