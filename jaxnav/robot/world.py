"""The continuous world of the laser-scanner robot: an occupancy grid in metres, a pose, kinematics.

Frame: ``x`` runs along the grid's columns and ``y`` along its rows, in metres; cell ``(row, col)``
covers ``x in [col * res, (col + 1) * res)``, ``y in [row * res, (row + 1) * res)``. Headings are
radians counter-clockwise from +x, so +90 deg is the robot's left when the map is drawn with
``origin="lower"`` (as :mod:`jaxnav.robot.evaluation` does). Everything outside the grid is blocked.

Kinematics of one control step (period ``dt`` = 0.5 s): the robot turns in place by the action's
angle (taking ``|angle| / turn_rate`` seconds at 1 to 1.5 rad/s), then drives ``speed * dt``
(0.25 m at 0.5 m/s) straight ahead. A step that would bring the round robot (radius ``radius``)
into a blocked cell is a collision: the pose does not move and the episode ends.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.errors import JaxnavError

SPEED = 0.5  # m/s, the paper's translational speed
TURN_RATE = (1.0, 1.5)  # rad/s, the paper's rotational speed range
DT = 0.5  # s, control period (one sample every 0.5 s)


class World(NamedTuple):
    """An occupancy grid in metres: ``blocked`` bool[H, W] and the cell size ``resolution`` (m)."""

    blocked: np.ndarray  # bool[H, W]
    resolution: float  # metres per cell

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) in metres."""
        return self.blocked.shape[1] * self.resolution, self.blocked.shape[0] * self.resolution


class Pose(NamedTuple):
    """A robot pose (any leading batch shape): ``x``, ``y`` (m) and ``heading`` (rad), f32[...]."""

    x: jnp.ndarray
    y: jnp.ndarray
    heading: jnp.ndarray


def wrap_angle(a, xp=jnp):
    """An angle wrapped to [-pi, pi)."""
    return (a + xp.pi) % (2 * xp.pi) - xp.pi


def drive(pose: Pose, turn, distance) -> Pose:
    """The pose after turning in place by ``turn`` (rad) and then driving ``distance`` (m) ahead."""
    heading = wrap_angle(pose.heading + turn)
    return Pose(pose.x + distance * jnp.cos(heading), pose.y + distance * jnp.sin(heading), heading)


def disc_hits(blocked, resolution: float, radius: float, x, y):
    """True where a disc of ``radius`` (m) at (``x``, ``y``) overlaps a blocked cell or leaves the grid.

    ``blocked`` bool[H, W] (JAX or NumPy); ``x``, ``y`` f32[] (vmap for batches). Exact: compares the
    distance from the centre to each nearby cell's box with the radius.
    """
    h, w = blocked.shape
    k = int(np.ceil(radius / resolution)) + 1
    cx, cy = x / resolution, y / resolution  # in cells
    col0, row0 = jnp.floor(cx).astype(jnp.int32), jnp.floor(cy).astype(jnp.int32)
    offs = jnp.arange(-k, k + 1, dtype=jnp.int32)
    rows, cols = row0 + offs[:, None], col0 + offs[None, :]
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    cell_blocked = jnp.where(inside, jnp.asarray(blocked)[jnp.clip(rows, 0, h - 1), jnp.clip(cols, 0, w - 1)], True)
    gx = jnp.maximum(jnp.maximum(cols - cx, cx - (cols + 1)), 0.0)
    gy = jnp.maximum(jnp.maximum(rows - cy, cy - (rows + 1)), 0.0)
    near = (gx * gx + gy * gy) * resolution**2 < radius * radius
    off_grid = (cx - radius / resolution < 0) | (cy - radius / resolution < 0) | \
        (cx + radius / resolution > w) | (cy + radius / resolution > h)
    return jnp.any(near & cell_blocked) | off_grid


def segment_hits(blocked, resolution: float, radius: float, pose: Pose, distance: float):
    """True where the disc collides anywhere along the straight drive of ``distance`` (m) from ``pose``.

    Checks the disc at sub-steps of at most half a cell (a disc of radius >= one cell cannot slip
    through a blocked cell between two checks).
    """
    n = max(int(np.ceil(distance / (0.5 * resolution))), 1)
    s = jnp.linspace(0.0, distance, n + 1)
    xs = pose.x + s * jnp.cos(pose.heading)
    ys = pose.y + s * jnp.sin(pose.heading)
    return jnp.any(jax.vmap(lambda a, b: disc_hits(blocked, resolution, radius, a, b))(xs, ys))


def clearance_np(blocked: np.ndarray, resolution: float) -> np.ndarray:
    """f32[H, W]: a lower bound (m) on the distance from each cell's centre to any blocked cell or the grid's edge."""
    from scipy.ndimage import distance_transform_edt

    padded = np.pad(np.asarray(blocked, bool), 1, constant_values=True)
    d = distance_transform_edt(~padded)[1:-1, 1:-1]  # centre-to-centre, in cells
    return np.maximum(d - math.sqrt(0.5), 0.0).astype(np.float32) * np.float32(resolution)  # box half-diagonal


def inflate(blocked: np.ndarray, resolution: float, radius: float) -> np.ndarray:
    """bool[H, W]: the cells whose centre a disc of ``radius`` cannot occupy (exact, by :func:`disc_hits`)."""
    blocked = np.asarray(blocked, bool)
    h, w = blocked.shape
    rows, cols = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    xs = ((cols + 0.5) * resolution).ravel().astype(np.float32)
    ys = ((rows + 0.5) * resolution).ravel().astype(np.float32)
    fn = jax.jit(jax.vmap(lambda a, b: disc_hits(blocked, resolution, radius, a, b)))
    return np.asarray(fn(xs, ys)).reshape(h, w)


# ---------------------------------------------------------------------------- maps


def office_floor(seed: int, width_m: float = 16.0, height_m: float = 10.0, resolution: float = 0.05,
                 rooms_per_side: int = 3, corridor_m: float = 1.6, door_m: float = 0.9,
                 furniture_per_room: int = 2, wall_m: float = 0.1) -> World:
    """A seeded office floor: outer walls, a corridor along x, rooms on both sides with doors, furniture blocks.

    ``rooms_per_side=0`` makes one open lab (outer walls and ``furniture_per_room`` blocks), like the paper's.
    """
    rng = np.random.default_rng(seed)
    h, w = round(height_m / resolution), round(width_m / resolution)
    def cells(m):
        return max(round(m / resolution), 1)

    t = cells(wall_m)
    blocked = np.zeros((h, w), bool)
    blocked[:t], blocked[-t:], blocked[:, :t], blocked[:, -t:] = True, True, True, True
    if rooms_per_side == 0:  # one open lab: outer walls and furniture only
        _furnish(rng, blocked, (t, h - t), (t, w - t), furniture_per_room, cells, None)
        return World(blocked, float(resolution))
    mid = h // 2 + int(rng.integers(-cells(0.8), cells(0.8) + 1))
    half = cells(corridor_m) // 2
    lo, hi = mid - half, mid + half  # corridor rows [lo, hi)
    blocked[lo - t:lo, :] = True
    blocked[hi:hi + t, :] = True
    for side, (r0, r1) in enumerate(((t, lo - t), (hi + t, h - t))):
        cuts = np.sort(rng.uniform(0.2, 0.8, rooms_per_side - 1))
        xs = [t] + [int(c * w) for c in cuts] + [w - t]
        for i in range(len(xs) - 1):
            a, b = xs[i], xs[i + 1]
            if i > 0:
                blocked[r0:r1, a - t // 2 - (t % 2):a + t // 2] = True
            dw = cells(door_m)
            if b - a - 2 * t > dw:
                d0 = int(rng.integers(a + t, b - t - dw + 1))
                wall_rows = slice(lo - t, lo) if side == 0 else slice(hi, hi + t)
                blocked[wall_rows, d0:d0 + dw] = False
                door_cols = (d0, d0 + dw)
            else:
                door_cols = (a, a)
            _furnish(rng, blocked, (r0, r1), (a, b), furniture_per_room, cells, door_cols)
    return World(blocked, float(resolution))


def _furnish(rng, blocked, rows, cols, count, cells, door_cols) -> None:
    """Place ``count`` furniture blocks (0.4-1.6 m) inside rows/cols, 0.6 m from walls and away from the door."""
    (r0, r1), (a, b) = rows, cols
    gap = cells(0.6)
    for _ in range(count):
        fh, fw = cells(rng.uniform(0.4, 1.2)), cells(rng.uniform(0.4, 1.6))
        if r1 - r0 - fh - 2 * gap <= 0 or b - a - fw - 2 * gap <= 0:
            continue
        fr = int(rng.integers(r0 + gap, r1 - fh - gap + 1))
        fc = int(rng.integers(a + gap, b - fw - gap + 1))
        if door_cols is not None and fc < door_cols[1] + gap and fc + fw > door_cols[0] - gap:
            continue
        blocked[fr:fr + fh, fc:fc + fw] = True


def load_movingai(path: str | Path, resolution: float) -> World:
    """A Moving AI ``.map`` file as a world of ``resolution`` metres a cell (rows are y, columns x)."""
    from jaxnav.maps.mapio import read_map

    if not (resolution > 0 and np.isfinite(resolution)):
        raise JaxnavError(f"{path}: cell size must be a positive number of metres, got {resolution!r}")
    return World(read_map(path).blocked.copy(), float(resolution))
