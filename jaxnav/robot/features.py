"""The robot's input state (12 numbers) and its 5 actions, and the ROS ``LaserScan`` adapter.

Feature order (the authors' order), f32[12]:

====  ==========================================================================
0-7   section averages (m) of the 720 ranges, 8 sections of 90 beams (22.5 deg each),
      section 0 from -90 deg (right) to section 7 ending at +90 deg (left)
8     distance to the goal (m)
9     angle to the goal (rad): relative to the heading, wrapped to [-pi, pi) by default;
      the world-frame bearing ``atan2(dy, dx)`` with ``goal_angle = "world"`` (the authors')
10    absolute heading (rad, wrapped to [-pi, pi), as odometry reports it)
11    previous action's class index (0..4; 0 at a trace's start)
====  ==========================================================================

Actions, class index -> turn relative to the heading (the authors' class order):
``0: 0 deg, 1: +45 deg (left), 2: +90 deg, 3: -45 deg (right), 4: -90 deg`` (:data:`ACTION_ANGLES`).

Real scanners: ``NaN`` is an erroneous reading and raises :class:`~jaxnav.errors.JaxnavError`;
``+inf`` means no return and counts as ``range_max``; ``-inf`` means closer than ``range_min``
and counts as 0; finite readings are clipped to ``[0, range_max]`` (REP 117's conventions).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from jaxnav.errors import JaxnavError
from jaxnav.robot.lidar import MAX_RANGE, NUM_BEAMS
from jaxnav.robot.world import wrap_angle

ACTION_ANGLES_DEG = (0.0, 45.0, 90.0, -45.0, -90.0)
ACTION_ANGLES = tuple(math.radians(a) for a in ACTION_ANGLES_DEG)
NUM_ACTIONS = 5
NUM_SECTIONS = 8
NUM_FEATURES = 12
SECTIONS = slice(0, 8)
DISTANCE, ANGLE, HEADING, PREV_ACTION = 8, 9, 10, 11
GOAL_ANGLES = ("relative", "world")


def action_turn(action, sign: float = 1.0):
    """f32[...]: the heading change (rad) of action class indices ``action`` (``sign=-1`` inverts turns)."""
    return jnp.asarray(ACTION_ANGLES, jnp.float32)[action] * jnp.float32(sign)


def nearest_action(turn, xp=jnp):
    """i32[...]: the action class nearest a heading change ``turn`` (rad); beyond +-90 deg clips to +-90."""
    angles = xp.asarray(ACTION_ANGLES, dtype=xp.float32)
    t = xp.clip(xp.asarray(turn, dtype=xp.float32), -math.pi / 2, math.pi / 2)
    return xp.argmin(xp.abs(t[..., None] - angles), axis=-1).astype(xp.int32)


def section_means(ranges, num_sections: int = NUM_SECTIONS, xp=jnp):
    """f32[..., 8]: the means of ``ranges`` f32[..., B] over ``num_sections`` equal consecutive blocks."""
    b = ranges.shape[-1]
    return xp.mean(xp.reshape(ranges, ranges.shape[:-1] + (num_sections, b // num_sections)), axis=-1)


def goal_terms(x, y, heading, goal_x, goal_y, goal_angle: str = "relative", xp=jnp):
    """(distance f32[...], angle f32[...]) to the goal; ``goal_angle``: relative | world (see the module doc)."""
    dx, dy = goal_x - x, goal_y - y
    bearing = xp.arctan2(dy, dx)
    angle = wrap_angle(bearing - heading, xp) if goal_angle == "relative" else bearing
    return xp.sqrt(dx * dx + dy * dy), angle


def assemble(sections, distance, angle, heading, prev_action, xp=jnp):
    """f32[..., 12]: the feature vector from its parts (the order of the module doc)."""
    f32 = xp.float32
    tail = xp.stack([xp.asarray(distance, f32), xp.asarray(angle, f32), wrap_angle(xp.asarray(heading, f32), xp),
                     xp.asarray(prev_action, f32)], axis=-1)
    return xp.concatenate([xp.asarray(sections, f32), tail], axis=-1)


def features_from_laserscan(ranges, angle_min: float, angle_increment: float, goal_distance: float,
                            goal_angle: float, heading: float, prev_action: int, range_min: float = 0.0,
                            range_max: float = MAX_RANGE, num_beams: int = NUM_BEAMS) -> np.ndarray:
    """f32[12]: the agent's input from a ROS-style scan (``ranges``, ``angle_min``, ``angle_increment``).

    The beams at angles in [-90, +90) deg are kept (a wider scan, e.g. a UTM-30LX's 270 deg, is cut);
    there must be exactly ``num_beams`` of them. ``goal_angle`` must follow the trained model's
    ``goal_angle`` setting (relative to the heading by default). See the module doc for inf and NaN.
    """
    r = np.asarray(ranges, np.float64).ravel()
    inc = float(angle_increment)
    if not (math.isfinite(inc) and inc != 0 and math.isfinite(float(angle_min))):
        raise JaxnavError(f"laser scan: angle_min={angle_min!r}, angle_increment={angle_increment!r} must be finite, "
                          "increment non-zero")
    angles = float(angle_min) + inc * np.arange(r.size)
    if inc < 0:  # a scan listed left to right: put it right to left
        r, angles = r[::-1], angles[::-1]
    half = abs(inc) / 2
    keep = (angles >= -math.pi / 2 - half) & (angles < math.pi / 2 - half)
    if int(keep.sum()) != num_beams:
        raise JaxnavError(f"laser scan: {int(keep.sum())} of its {r.size} beams lie in [-90, +90) deg "
                          f"(angle_min={float(angle_min):.6g}, angle_increment={inc:.6g}); expected {num_beams}")
    r = r[keep]
    if np.isnan(r).any():
        raise JaxnavError(f"laser scan: {int(np.isnan(r).sum())} NaN range(s) in [-90, +90) deg (first at beam "
                          f"{int(np.flatnonzero(np.isnan(r))[0])}); NaN is an erroneous reading, filter the scan first")
    r = np.where(np.isposinf(r), range_max, np.where(np.isneginf(r), 0.0, r))
    r = np.clip(r, 0.0, range_max)  # finite readings below range_min are kept as they are
    for name, v in (("goal_distance", goal_distance), ("goal_angle", goal_angle), ("heading", heading)):
        if not math.isfinite(float(v)):
            raise JaxnavError(f"laser scan features: {name}={v!r} must be finite")
    if int(prev_action) not in range(NUM_ACTIONS):
        raise JaxnavError(f"laser scan features: prev_action={prev_action!r} must be a class index 0..4")
    sections = section_means(r, NUM_SECTIONS, np)
    return np.asarray(assemble(sections, goal_distance, goal_angle, heading, int(prev_action), np), np.float32)
