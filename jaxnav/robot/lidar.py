"""The simulated laser scanner: 720 beams over [-90, +90) deg, 30 m, exact grid traversal in JAX.

Beam ``i`` points at ``angle_min + i * angle_increment`` in the robot frame (``angle_min = -pi/2``,
``angle_increment = pi / 720``: the layout of a ROS ``sensor_msgs/LaserScan``); index 0 is the
robot's right. A range is the distance from the scanner (the robot's centre) to the first blocked
cell the beam enters, capped at ``max_range``; outside the grid counts as blocked.

:func:`cast` is an Amanatides-Woo traversal (cell by cell, exact up to float rounding) that skips
ahead through open space: in a free cell whose centre is ``c`` metres from anything blocked
(:func:`jaxnav.robot.world.clearance_np`), no blocked cell lies within ``c - res / sqrt(2)`` of any
point of that cell, so the beam may jump that far and resume the exact traversal. The jump never
passes a blocked cell, so the result is the exact traversal's. :func:`cast_fast` (the default) is
the same traversal with one look-up a step; :func:`cast_pool` / :func:`scan_pool` run a whole batch
of beams through a pool of lanes refilled as beams end. Library functions are undecorated;
callers apply ``jax.jit(jax.vmap(...))`` (see :func:`make_scanner`). :func:`cast_reference_np` is the
slow obvious NumPy reference (fixed tiny steps), used by the tests and the benchmark.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.errors import InputError
from jaxnav.robot.world import Pose, clearance_np

NUM_BEAMS = 720
MAX_BEAMS = 7200  # 0.025 deg apart: finer than any scanner the features meet
FOV = (-math.pi / 2, math.pi / 2)
MAX_RANGE = 30.0
ANGLE_MIN = -math.pi / 2
ANGLE_INCREMENT = math.pi / NUM_BEAMS


class ScanMap(NamedTuple):
    """A grid prepared for casting: ``blocked`` bool[H, W], ``clear`` f32[H, W] (cells, safe jump from the cell).

    ``code`` f32[H + 2, W + 2] is both in one array with a one-cell border: -1 where blocked (the
    border too: outside the grid counts as blocked), else ``clear`` (what :func:`cast_fast` reads,
    one look-up a step).
    """

    blocked: jnp.ndarray  # bool[H, W]
    clear: jnp.ndarray  # f32[H, W] in cells
    code: jnp.ndarray  # f32[H + 2, W + 2]


class ScanSettings(NamedTuple):
    """Static scanner settings."""

    resolution: float  # m per cell
    max_range: float = MAX_RANGE  # m
    num_beams: int = NUM_BEAMS
    angle_min: float = ANGLE_MIN
    angle_increment: float = ANGLE_INCREMENT
    noise_std: float = 0.0  # m, Gaussian range noise
    dropout: float = 0.0  # probability a beam returns nothing (reported as max_range)
    max_steps: int = 0  # traversal iterations; 0: H + W + 4 (enough for any beam)
    method: str = "fast"  # fast: cast_fast (one look-up a step); two_lookups: cast (the earlier form)


def with_beams(settings: ScanSettings, beams: int) -> ScanSettings:
    """``settings`` with ``beams`` beams evenly over [-90, +90) deg (beam i at -90 + i x 180 / beams deg).

    ``with_beams(s, 720)`` is the default layout exactly. InputError (naming the value) unless ``beams``
    is an integer in 8..MAX_BEAMS (every one of the 8 sections needs a beam).
    """
    if isinstance(beams, bool) or not isinstance(beams, (int, np.integer)) or not 8 <= beams <= MAX_BEAMS:
        raise InputError(f"scanner beams = {beams!r}: expected an integer in 8..{MAX_BEAMS} "
                         "(beams over [-90, +90) deg; each of the 8 sections needs one)")
    return settings._replace(num_beams=int(beams), angle_min=ANGLE_MIN, angle_increment=math.pi / int(beams))


def prepare(blocked: np.ndarray, resolution: float) -> ScanMap:
    """The :class:`ScanMap` of a grid (host NumPy, once per map)."""
    blocked = np.asarray(blocked, bool)
    c = clearance_np(blocked, resolution) / np.float32(resolution) - np.float32(math.sqrt(0.5))
    clear = (np.maximum(c, 0.0) * (~blocked)).astype(np.float32)
    code = np.pad(np.where(blocked, np.float32(-1.0), clear), 1, constant_values=-1.0).astype(np.float32)
    return ScanMap(jnp.asarray(blocked), jnp.asarray(clear), jnp.asarray(code))


def beam_angles(settings: ScanSettings) -> np.ndarray:
    """f32[B]: the beam angles in the robot frame (rad)."""
    return (settings.angle_min + settings.angle_increment * np.arange(settings.num_beams)).astype(np.float32)


def cast(scan_map: ScanMap, max_cells: float, max_steps: int, ox, oy, angle):
    """Distance (cells, f32[]) from (``ox``, ``oy``) along ``angle`` to the first blocked cell (<= max_cells)."""
    h, w = scan_map.blocked.shape
    dx, dy = jnp.cos(angle), jnp.sin(angle)
    tiny = jnp.float32(1e-12)
    inv_x = 1.0 / jnp.where(jnp.abs(dx) < tiny, tiny, dx)
    inv_y = 1.0 / jnp.where(jnp.abs(dy) < tiny, tiny, dy)
    step_x = jnp.where(dx > 0, 1, -1).astype(jnp.int32)
    step_y = jnp.where(dy > 0, 1, -1).astype(jnp.int32)
    edge_x = jnp.where(dx > 0, 1.0, 0.0)
    edge_y = jnp.where(dy > 0, 1.0, 0.0)
    margin = jnp.float32(1e-3)

    def cell_at(t):
        return jnp.floor(ox + t * dx).astype(jnp.int32), jnp.floor(oy + t * dy).astype(jnp.int32)

    def look(ix, iy):
        inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        r, c = jnp.clip(iy, 0, h - 1), jnp.clip(ix, 0, w - 1)
        return jnp.where(inside, scan_map.blocked[r, c], True), jnp.where(inside, scan_map.clear[r, c], 0.0)

    zero = jnp.zeros_like(ox + oy + angle, jnp.float32)  # varies like the inputs (shard_map, vmap)
    ix0, iy0 = cell_at(zero)
    hit0, _ = look(ix0, iy0)

    def cond(s):
        _, _, _, done, k = s
        return (~done) & (k < max_steps)

    def body(s):
        t, ix, iy, done, k = s
        _, jump = look(ix, iy)
        tx = jnp.where(jnp.abs(dx) < tiny, jnp.inf, (ix + edge_x - ox) * inv_x)
        ty = jnp.where(jnp.abs(dy) < tiny, jnp.inf, (iy + edge_y - oy) * inv_y)
        t_exit = jnp.maximum(jnp.minimum(tx, ty), t)
        skip = t + jump - margin > t_exit
        t_skip = t + jump - margin
        sx, sy = cell_at(t_skip)
        by_x = tx <= ty
        nx = jnp.where(skip, sx, jnp.where(by_x, ix + step_x, ix))
        ny = jnp.where(skip, sy, jnp.where(by_x, iy, iy + step_y))
        nt = jnp.where(skip, t_skip, t_exit)
        hit, _ = look(nx, ny)
        done = hit | (nt >= max_cells)
        return nt, nx, ny, done, k + 1

    init = (zero, ix0, iy0, hit0, zero.astype(jnp.int32))
    t, *_ = jax.lax.while_loop(cond, body, init)
    return jnp.minimum(t, max_cells)


def cast_fast(scan_map: ScanMap, max_cells: float, max_steps: int, ox, oy, angle):
    """:func:`cast` with one look-up a step: f32[] distance (cells) to the first blocked cell (<= max_cells).

    The same traversal and skip rule as :func:`cast` (so the same result up to float rounding), but the
    current cell's safe jump is carried in the loop state and read, with the blocked flag, from the
    bordered ``code`` array in one gather (indices clipped into the border, which is blocked).
    """
    hp, wp = scan_map.code.shape
    dx, dy = jnp.cos(angle), jnp.sin(angle)
    tiny = jnp.float32(1e-12)
    flat_x = jnp.abs(dx) < tiny
    flat_y = jnp.abs(dy) < tiny
    inv_x = 1.0 / jnp.where(flat_x, tiny, dx)
    inv_y = 1.0 / jnp.where(flat_y, tiny, dy)
    step_x = jnp.where(dx > 0, 1, -1).astype(jnp.int32)
    step_y = jnp.where(dy > 0, 1, -1).astype(jnp.int32)
    edge_x = jnp.where(dx > 0, 1.0, 0.0) - ox
    edge_y = jnp.where(dy > 0, 1.0, 0.0) - oy
    margin = jnp.float32(1e-3)
    code = scan_map.code.reshape(-1)

    def look(ix, iy):  # the code of grid cell (ix, iy); anything outside reads the blocked border
        return code[jnp.clip(iy + 1, 0, hp - 1) * wp + jnp.clip(ix + 1, 0, wp - 1)]

    zero = jnp.zeros_like(ox + oy + angle, jnp.float32)
    ix0, iy0 = jnp.floor(ox).astype(jnp.int32), jnp.floor(oy).astype(jnp.int32)
    v0 = look(ix0, iy0)

    def cond(s):
        t, _, _, v, k = s
        return (v >= 0) & (t < max_cells) & (k < max_steps)

    def body(s):
        t, ix, iy, jump, k = s
        tx = jnp.where(flat_x, jnp.inf, (ix + edge_x) * inv_x)
        ty = jnp.where(flat_y, jnp.inf, (iy + edge_y) * inv_y)
        t_exit = jnp.maximum(jnp.minimum(tx, ty), t)
        t_skip = t + jump - margin
        skip = t_skip > t_exit
        by_x = tx <= ty
        sx = jnp.floor(ox + t_skip * dx).astype(jnp.int32)
        sy = jnp.floor(oy + t_skip * dy).astype(jnp.int32)
        nx = jnp.where(skip, sx, jnp.where(by_x, ix + step_x, ix))
        ny = jnp.where(skip, sy, jnp.where(by_x, iy, iy + step_y))
        nt = jnp.where(skip, t_skip, t_exit)
        return nt, nx, ny, look(nx, ny), k + 1

    t, *_ = jax.lax.while_loop(cond, body, (zero, ix0, iy0, v0, zero.astype(jnp.int32)))
    return jnp.minimum(t, max_cells)


def cast_pool(scan_map: ScanMap, max_cells: float, max_steps: int, ox, oy, angle, lanes: int = 2048,
              refill_every: int = 4):
    """f32[N]: :func:`cast_fast` of N beams (``ox``, ``oy`` in cells, ``angle``: f32[N]) through a pool of lanes.

    A vmapped traversal runs every lane until the batch's longest beam ends (per robot ~5x the mean
    step count on the lab map). Here ``lanes`` lanes step together and a lane whose beam has ended writes
    its range and takes the next beam (checked every ``refill_every`` steps), so the loop runs about
    ``sum(steps) / lanes`` times plus one longest beam. Each beam's steps are exactly :func:`cast_fast`'s.
    """
    n = ox.shape[0]
    lanes = max(min(lanes, n), 1)
    hp, wp = scan_map.code.shape
    code = scan_map.code.reshape(-1)
    tiny = jnp.float32(1e-12)
    margin = jnp.float32(1e-3)
    cos_a, sin_a = jnp.cos(angle), jnp.sin(angle)

    def look(ix, iy):
        return code[jnp.clip(iy + 1, 0, hp - 1) * wp + jnp.clip(ix + 1, 0, wp - 1)]

    def fresh(b):  # the state of beams b i32[L] at their start: (x0, y0, dx, dy, t, ix, iy, v, k)
        x0, y0, dx, dy = ox[b], oy[b], cos_a[b], sin_a[b]
        ix, iy = jnp.floor(x0).astype(jnp.int32), jnp.floor(y0).astype(jnp.int32)
        zero = jnp.zeros_like(x0)
        return x0, y0, dx, dy, zero, ix, iy, look(ix, iy), zero.astype(jnp.int32)

    def going(t, v, k):
        return (v >= 0) & (t < max_cells) & (k < max_steps)

    def advance(x0, y0, dx, dy, t, ix, iy, jump, k):
        flat_x, flat_y = jnp.abs(dx) < tiny, jnp.abs(dy) < tiny
        inv_x = 1.0 / jnp.where(flat_x, tiny, dx)
        inv_y = 1.0 / jnp.where(flat_y, tiny, dy)
        tx = jnp.where(flat_x, jnp.inf, (ix + jnp.where(dx > 0, 1.0, 0.0) - x0) * inv_x)
        ty = jnp.where(flat_y, jnp.inf, (iy + jnp.where(dy > 0, 1.0, 0.0) - y0) * inv_y)
        t_exit = jnp.maximum(jnp.minimum(tx, ty), t)
        t_skip = t + jump - margin
        skip = t_skip > t_exit
        by_x = tx <= ty
        sx = jnp.floor(x0 + t_skip * dx).astype(jnp.int32)
        sy = jnp.floor(y0 + t_skip * dy).astype(jnp.int32)
        nx = jnp.where(skip, sx, jnp.where(by_x, ix + jnp.where(dx > 0, 1, -1), ix))
        ny = jnp.where(skip, sy, jnp.where(by_x, iy, iy + jnp.where(dy > 0, 1, -1)))
        return jnp.where(skip, t_skip, t_exit), nx, ny, look(nx, ny), k + 1

    def cond(s):
        return s[1].any()

    def body(s):
        beam, live, nxt, out, st = s
        x0, y0, dx, dy, t, ix, iy, v, k = st
        for _ in range(refill_every):
            act = live & going(t, v, k)
            moved = advance(x0, y0, dx, dy, t, ix, iy, v, k)
            t, ix, iy, v, k = (jnp.where(act, a, b) for a, b in zip(moved, (t, ix, iy, v, k)))
        fin = live & ~going(t, v, k)
        out = out.at[jnp.where(fin, beam, n)].set(jnp.minimum(t, max_cells))
        nb = nxt + jnp.cumsum(fin.astype(jnp.int32)) - 1
        take = fin & (nb < n)
        new = fresh(jnp.clip(nb, 0, n - 1))
        st = tuple(jnp.where(take, a, b) for a, b in zip(new, (x0, y0, dx, dy, t, ix, iy, v, k)))
        beam = jnp.where(fin, jnp.where(take, nb, n), beam)
        return beam, jnp.where(fin, take, live), nxt + fin.sum(dtype=jnp.int32), out, st

    vz = jnp.zeros_like(ox[0], jnp.int32)  # varies like the inputs (shard_map)
    first = jnp.arange(lanes, dtype=jnp.int32) + vz
    init = (first, jnp.ones(lanes, bool) & (vz == 0), lanes + vz, jnp.zeros(n + 1, jnp.float32) + vz, fresh(first))
    return jax.lax.while_loop(cond, body, init)[3][:n]


def scan_pool(scan_map: ScanMap, settings: ScanSettings, poses: Pose, lanes: int = 2048):
    """f32[N, B]: noise-free scans of a batch of poses (f32[N] each) through :func:`cast_pool` (one pool of beams)."""
    res = settings.resolution
    h, w = scan_map.blocked.shape
    max_steps = settings.max_steps or (h + w + 4)
    angles = poses.heading[:, None] + jnp.asarray(beam_angles(settings))[None]
    shape = angles.shape
    ox = jnp.broadcast_to(poses.x[:, None] / res, shape).reshape(-1)
    oy = jnp.broadcast_to(poses.y[:, None] / res, shape).reshape(-1)
    r = cast_pool(scan_map, settings.max_range / res, max_steps, ox, oy, angles.reshape(-1), lanes)
    return (r * res).reshape(shape)


def scan(scan_map: ScanMap, settings: ScanSettings, pose: Pose, key=None):
    """f32[B]: the ranges (m) of one scan from ``pose`` (one robot; vmap for many); ``key`` for noise/dropout."""
    res = settings.resolution
    h, w = scan_map.blocked.shape
    max_steps = settings.max_steps or (h + w + 4)
    angles = pose.heading + jnp.asarray(beam_angles(settings))
    fn = cast_fast if settings.method == "fast" else cast

    def ray(a):
        return fn(scan_map, settings.max_range / res, max_steps, pose.x / res, pose.y / res, a)

    ranges = jax.vmap(ray)(angles) * res
    if key is not None and (settings.noise_std > 0 or settings.dropout > 0):
        k_noise, k_drop = jax.random.split(key)
        ranges = ranges + settings.noise_std * jax.random.normal(k_noise, ranges.shape)
        ranges = jnp.where(jax.random.uniform(k_drop, ranges.shape) < settings.dropout, settings.max_range, ranges)
        ranges = jnp.clip(ranges, 0.0, settings.max_range)
    return ranges


def scan_many(scan_map: ScanMap, settings: ScanSettings, poses: Pose, chunk: int = 1):
    """f32[N, B]: :func:`scan` over a batch of poses (f32[N] each), ``chunk`` robots vmapped at a time.

    A vmapped traversal runs as long as its longest beam, so small chunks (one robot's 720 beams)
    are faster on a CPU than one huge batch (measured in ``benchmarks/lidar.py``).
    """
    return jax.lax.map(lambda p: scan(scan_map, settings, p), poses, batch_size=chunk)


def make_scanner(scan_map: ScanMap, settings: ScanSettings, chunk: int = 1):
    """``fn(pose) -> f32[N, B]``: :func:`scan_many` jitted (the edge)."""
    return jax.jit(lambda p: scan_many(scan_map, settings, p, chunk))


def cast_reference_np(blocked: np.ndarray, ox: np.ndarray, oy: np.ndarray, angle: np.ndarray,
                      max_cells: float, step: float = 1e-3) -> np.ndarray:
    """f64[N]: the slow reference: march each beam by ``step`` cells until its point is in a blocked cell.

    ``ox``, ``oy``, ``angle`` f64[N] in cells and radians. Error: the result overshoots the exact one by
    less than ``step``, except where a beam clips a blocked cell's corner by a chord shorter than ``step``.
    """
    blocked = np.asarray(blocked, bool)
    h, w = blocked.shape
    ox, oy, angle = (np.asarray(a, np.float64) for a in (ox, oy, angle))
    dx, dy = np.cos(angle), np.sin(angle)
    out = np.full(ox.shape, max_cells, np.float64)
    live = np.ones(ox.shape, bool)
    for k in range(int(np.ceil(max_cells / step)) + 1):
        if not live.any():
            break
        t = k * step
        ix, iy = np.floor(ox + t * dx).astype(np.int64), np.floor(oy + t * dy).astype(np.int64)
        inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        hit = ~inside
        hit[inside] = blocked[iy[inside], ix[inside]]
        new = live & hit
        out[new] = min(t, max_cells)
        live &= ~hit
    return out
