"""The robot's input state (12 numbers) and its 5 actions, and the ROS ``LaserScan`` adapter.

Feature order (the authors' order), f32[12]:

====  ==========================================================================
0-7   section averages (m) of the scan, 8 sections of 22.5 deg, section 0 from -90 deg (right)
      to section 7 ending at +90 deg (left); each the mean of the beams whose angle falls in it
      (90 beams each for the paper's 720)
8     distance to the goal (m)
9     angle to the goal (rad): relative to the heading, wrapped to [-pi, pi) by default;
      the world-frame bearing ``atan2(dy, dx)`` with ``goal_angle = "world"`` (the authors')
10    absolute heading (rad, wrapped to [-pi, pi), as odometry reports it)
11    previous action's class index (0..4; 0 at a trace's start)
====  ==========================================================================

Actions, class index -> turn relative to the heading (the authors' class order):
``0: 0 deg, 1: +45 deg (left), 2: +90 deg, 3: -45 deg (right), 4: -90 deg`` (:data:`ACTION_ANGLES`).

Real scanners (:func:`features_from_laserscan`): any ROS ``LaserScan`` whose beams cover
[-90, +90) deg, at any increment, listed either way, with ``angle_min`` anywhere (angles are
wrapped to [-pi, pi); beams behind the robot are ignored). A beam at angle ``a`` lies in section
``k`` when ``-90 + 22.5 k <= a < -90 + 22.5 (k + 1)`` deg, each edge moved down by
:data:`ANGLE_TOLERANCE` so that a beam a float32 rounding below an edge counts as on it.
``NaN`` is an erroneous reading and raises :class:`~jaxnav.errors.JaxnavError`; ``+inf`` means
no return and counts as ``range_max``; ``-inf`` means closer than ``range_min`` and counts as 0;
finite readings are clipped to ``[0, range_max]`` (REP 117's conventions).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from jaxnav.errors import JaxnavError
from jaxnav.robot.lidar import MAX_RANGE
from jaxnav.robot.world import wrap_angle

ACTION_ANGLES_DEG = (0.0, 45.0, 90.0, -45.0, -90.0)
ACTION_ANGLES = tuple(math.radians(a) for a in ACTION_ANGLES_DEG)
NUM_ACTIONS = 5
NUM_SECTIONS = 8
NUM_FEATURES = 12
SECTIONS = slice(0, 8)
DISTANCE, ANGLE, HEADING, PREV_ACTION = 8, 9, 10, 11
GOAL_ANGLES = ("relative", "world")
SECTION_WIDTH = math.pi / NUM_SECTIONS  # rad, 22.5 deg
ANGLE_TOLERANCE = 1e-5  # rad: a beam this close below a section edge counts as on it (float32 angle fields)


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


def beam_sections(angle_min: float, angle_increment: float, num_beams: int) -> tuple[np.ndarray, np.ndarray]:
    """(section i32[B], wrapped angle f64[B]) of beam ``i`` at ``angle_min + i * angle_increment``; -1 outside.

    The angle is wrapped to [-pi, pi); a beam outside [-90, +90) deg (behind the robot) gets section -1.
    Edges are moved down by ``eps = min(ANGLE_TOLERANCE, |angle_increment| / 4)`` (see the module doc).
    """
    inc = float(angle_increment)
    a = float(angle_min) + inc * np.arange(int(num_beams), dtype=np.float64)
    a = np.mod(a + math.pi, 2 * math.pi) - math.pi
    eps = min(ANGLE_TOLERANCE, abs(inc) / 4)
    inside = (a >= -math.pi / 2 - eps) & (a < math.pi / 2 - eps)
    k = np.clip(np.floor((a + math.pi / 2 + eps) / SECTION_WIDTH), 0, NUM_SECTIONS - 1).astype(np.int32)
    return np.where(inside, k, -1).astype(np.int32), a


def section_means_by(ranges, section, xp=jnp):
    """f32[..., 8]: the mean of ``ranges`` f32[..., B] over the beams of each section (``section`` i32[B], static).

    ``section`` comes from :func:`beam_sections` (-1: the beam is ignored; every section needs a beam).
    Where the sections are 8 equal consecutive blocks covering every beam (the paper's 720 beams, or 360)
    this is :func:`section_means` itself (the same arithmetic, bit for bit); otherwise each section is
    the mean of its beams gathered by index.
    """
    section = np.asarray(section)
    b = section.shape[0]
    if b % NUM_SECTIONS == 0 and np.array_equal(section, np.repeat(np.arange(NUM_SECTIONS), b // NUM_SECTIONS)):
        return section_means(ranges, NUM_SECTIONS, xp)
    groups = [np.flatnonzero(section == k) for k in range(NUM_SECTIONS)]
    if any(g.size == 0 for g in groups):
        raise JaxnavError(f"scan sections: section {next(k for k, g in enumerate(groups) if not g.size)} "
                          "holds no beam")
    return xp.stack([xp.mean(xp.take(ranges, xp.asarray(g), axis=-1), axis=-1) for g in groups], axis=-1)


def _deg(a: float) -> str:
    return f"{math.degrees(a):.6g}"


def laserscan_sections(ranges, angle_min: float, angle_increment: float, range_max: float = MAX_RANGE) -> np.ndarray:
    """f64[8]: the 8 section means (m) of a ROS-style scan; JaxnavError (one line) where it does not cover [-90, +90).

    The scan covers the half-plane when its beams there leave no gap wider than one increment (the
    edges -90 and +90 deg count as beams). See the module doc for the sections, inf and NaN.
    """
    r = np.asarray(ranges, np.float64).ravel()
    inc = float(angle_increment)
    where = f"angle_min={float(angle_min):.6g}, angle_increment={inc:.6g}, {r.size} beams"
    if not (math.isfinite(inc) and inc != 0 and math.isfinite(float(angle_min))):
        raise JaxnavError(f"laser scan: angle_min={angle_min!r}, angle_increment={angle_increment!r} must be finite, "
                          "increment non-zero")
    section, angles = beam_sections(angle_min, inc, r.size)
    keep = np.flatnonzero(section >= 0)
    keep = keep[np.argsort(angles[keep], kind="stable")]  # right to left, whatever the listing order
    edges = np.concatenate([[-math.pi / 2], angles[keep], [math.pi / 2]])
    gaps = np.diff(edges)
    eps = min(ANGLE_TOLERANCE, abs(inc) / 4)
    if keep.size == 0 or gaps.max() > abs(inc) + eps:
        g = int(np.argmax(gaps))
        raise JaxnavError(f"laser scan: its beams do not cover [-90, +90) deg: nothing between {_deg(edges[g])} and "
                          f"{_deg(edges[g + 1])} deg ({where})")
    counts = np.bincount(section[keep], minlength=NUM_SECTIONS)
    if (counts == 0).any():
        k = int(np.flatnonzero(counts == 0)[0])
        lo = -90 + 22.5 * k
        raise JaxnavError(f"laser scan: no beam in section {k} [{lo:g}, {lo + 22.5:g}) deg ({where})")
    r, section = r[keep], section[keep]
    if np.isnan(r).any():
        first = int(keep[np.flatnonzero(np.isnan(r))[0]])
        raise JaxnavError(f"laser scan: {int(np.isnan(r).sum())} NaN range(s) in [-90, +90) deg (first at beam "
                          f"{first}; {where}); NaN is an erroneous reading, filter the scan first")
    r = np.where(np.isposinf(r), range_max, np.where(np.isneginf(r), 0.0, r))
    r = np.clip(r, 0.0, range_max)  # finite readings below range_min are kept as they are
    return np.asarray(section_means_by(r, section, np))


def features_from_laserscan(ranges, angle_min: float, angle_increment: float, goal_distance: float,
                            goal_angle: float, heading: float, prev_action: int, range_min: float = 0.0,
                            range_max: float = MAX_RANGE) -> np.ndarray:
    """f32[12]: the agent's input from a ROS-style scan (``ranges`` f[B], ``angle_min``, ``angle_increment``).

    Any scan whose beams cover [-90, +90) deg (:func:`laserscan_sections`): a UTM-30LX's 720 of 1,081
    beams, a TurtleBot3 LDS-01's 360 over 360 deg from ``angle_min = 0``, a SICK LMS1xx at 0.5 or 1 deg,
    a Hokuyo URG-04LX at 0.352 deg. ``goal_angle`` must follow the trained model's ``goal_angle``
    setting (relative to the heading by default). See the module doc for the sections, inf and NaN.
    """
    sections = laserscan_sections(ranges, angle_min, angle_increment, range_max)
    for name, v in (("goal_distance", goal_distance), ("goal_angle", goal_angle), ("heading", heading)):
        if not math.isfinite(float(v)):
            raise JaxnavError(f"laser scan features: {name}={v!r} must be finite")
    if int(prev_action) not in range(NUM_ACTIONS):
        raise JaxnavError(f"laser scan features: prev_action={prev_action!r} must be a class index 0..4")
    return np.asarray(assemble(sections, goal_distance, goal_angle, heading, int(prev_action), np), np.float32)
