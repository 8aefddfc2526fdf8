"""Datasets from A* traces: plan on the inflated grid, drive the simulated robot along the plan, sample.

One trace: a random start and goal cell (free in the grid inflated by the robot's radius plus a
margin, A*-reachable), A* (:func:`jaxnav.planning.optimal.astar`) on that inflated grid, then the teacher
drives: every control step it aims at the path point ``lookahead`` metres of path ahead of its
progress, quantises the heading change to the nearest of the 5 actions (the nearest safe one
when that one would come too close to a wall) and moves (:mod:`jaxnav.robot.world`'s kinematics).
A sample is taken at every step (every 0.5 s of driving): the state before the step and the
action's label. The motion is computed on the host; all scans are cast at once in JAX.

Measured alternatives for a hidden goal (``TeacherSettings.hidden_aim``; the README's "What was
tried" table): ``tangent`` (:func:`tangent_order` on the sections the robot senses, on the side the
A* path goes round, :func:`path_side`), ``bug`` (:func:`bug_order`), ``sensed`` (the tangent rule at
every step), ``goal`` (always aim at the goal) and ``pursuit``; ``no_reversal`` forbids turning
back within k steps of a turn where straight is safe. None beat the default ``farthest``.

Labels (:class:`LabelSettings`): by default the commanded action itself. The authors' choices
are switches: ``from_yaw`` (label from the odometry yaw change), ``wrap_yaw=False`` (yaw
differences not wrapped: a +-pi crossing becomes a +-90 deg label), ``lag=1`` (the label of
sample t is the turn made before t) and ``round_ranges`` (section averages rounded to whole
metres in the dataset only).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.errors import JaxnavError
from jaxnav.fileio import atomic_write_bytes
from jaxnav.planning.optimal import astar, make_workspace
from jaxnav.robot import features as F
from jaxnav.robot import lidar
from jaxnav.robot.world import DT, SPEED, Pose, World, clearance_np, inflate, wrap_angle

HIDDEN_AIMS = ("farthest", "pursuit", "tangent", "bug", "goal", "sensed")  # TeacherSettings.hidden_aim


@dataclasses.dataclass(frozen=True)
class TeacherSettings:
    """How traces are planned and driven."""

    radius: float = 0.2  # m, robot radius
    margin: float = 0.1  # m, extra inflation for planning
    lookahead: float = 0.75  # m of path: the teacher aims at the goal if in sight, else the farthest of 1..8 such steps
    straight_band: float = 0.75  # rad: keep straight (action 0) while the aim is within this of the heading
    min_distance: float = 0.5  # m, start-goal straight-line distance range
    max_distance: float = 8.0
    goal_radius: float = 0.5  # m, a trace ends inside this distance of the goal
    max_steps: int = 200  # per trace
    stall_steps: int = 8  # a trace whose path progress stalls this long is cut after its last advance
    hidden_aim: str = "farthest"  # goal hidden: farthest in-sight path point | pursuit (lookahead m on) | tangent
    hidden_band: float = 0.0  # rad: > 0: the straight band while the goal is hidden (else straight_band)
    no_reversal: int = 0  # > 0: within this many steps of a turn, a turn the other way becomes straight (if safe)
    tangent_clear: float = 1.0  # m: tangent: an action is open when its sections' mean range reaches this
    perturb: float = 0.0  # probability a step executes a random other safe action (the label stays the teacher's)
    goal_commit: float = 0.0  # m: > 0: aim at the goal while the first this-many metres towards it are free
    speed: float = SPEED
    dt: float = DT


@dataclasses.dataclass(frozen=True)
class LabelSettings:
    """How labels and inputs are made from a trace (defaults: correct; the authors' in configs/robot-faithful.yaml)."""

    goal_angle: str = "relative"  # relative | world
    from_yaw: bool = False  # derive labels from yaw changes instead of the commanded action
    wrap_yaw: bool = True  # with from_yaw: wrap yaw differences to [-pi, pi)
    lag: int = 0  # labels shifted this many steps late
    round_ranges: bool = False  # round section averages to whole metres (dataset only)


class Trace(NamedTuple):
    """One driven trace: poses f32[T+1, 3] (x, y, heading), executed actions i32[T], the teacher's i32[T]."""

    poses: np.ndarray
    actions: np.ndarray
    goal: np.ndarray  # f32[2] (x, y)
    path: np.ndarray  # f32[L, 2] (x, y) of the A* cells' centres
    taught: np.ndarray | None = None  # i32[T] the teacher's choices (differ from actions where perturbed)


class Dataset(NamedTuple):
    """A stream of samples: ``states`` f32[N, 12], ``labels`` i32[N], ``trace_start`` bool[N]."""

    states: np.ndarray
    labels: np.ndarray
    trace_start: np.ndarray


def cell_centres(cells: np.ndarray, resolution: float) -> np.ndarray:
    """f32[L, 2]: (x, y) in metres of cells i32[L, 2] given as (row, col)."""
    cells = np.asarray(cells)
    return ((cells[:, ::-1] + 0.5) * resolution).astype(np.float32)


class Planner:
    """Host-side helpers for one world: the inflated grid, its free cells, A* workspace, clearance."""

    def __init__(self, world: World, teacher: TeacherSettings):
        self.world, self.teacher = world, teacher
        self.inflated = inflate(world.blocked, world.resolution, teacher.radius + teacher.margin)
        self.sight = inflate(world.blocked, world.resolution, teacher.radius)  # where the disc cannot be
        self.free = np.argwhere(~self.inflated)
        if self.free.shape[0] < 2:
            raise JaxnavError("the map has no room for the robot: fewer than 2 free cells after inflation")
        self.workspace = make_workspace(self.inflated)
        self.clear = clearance_np(world.blocked, world.resolution)
        self._sections = None

    def sections(self, x: float, y: float, heading: float) -> np.ndarray:
        """f32[8]: the noise-free section averages (m) the robot senses at this pose (one jitted scan)."""
        if self._sections is None:
            scan_map = lidar.prepare(self.world.blocked, self.world.resolution)
            settings = lidar.ScanSettings(resolution=self.world.resolution)
            self._sections = jax.jit(lambda p: F.section_means(lidar.scan(scan_map, settings, Pose(p[0], p[1], p[2]))))
        return np.asarray(self._sections(jnp.asarray([x, y, heading], jnp.float32)))

    def safe(self, x: float, y: float) -> bool:
        """Conservatively True where the disc at (x, y) touches nothing (clearance of the containing cell)."""
        res = self.world.resolution
        h, w = self.world.blocked.shape
        c, r = math.floor(x / res), math.floor(y / res)
        if not (0 <= r < h and 0 <= c < w):
            return False
        return self.clear[r, c] - res * math.sqrt(0.5) >= self.teacher.radius

    def in_sight(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """True where the disc can slide along the straight segment (m) (the radius-inflated grid, every half cell)."""
        res = self.world.resolution
        n = max(math.ceil(math.hypot(x1 - x0, y1 - y0) / (0.5 * res)), 1)
        s = np.linspace(0.0, 1.0, n + 1)
        cols = np.floor((x0 + s * (x1 - x0)) / res).astype(np.int64)
        rows = np.floor((y0 + s * (y1 - y0)) / res).astype(np.int64)
        h, w = self.inflated.shape
        if (rows < 0).any() or (cols < 0).any() or (rows >= h).any() or (cols >= w).any():
            return False
        return not self.sight[rows[1:], cols[1:]].any()

    def segment_safe(self, x: float, y: float, heading: float, distance: float) -> bool:
        """True where every half-cell sub-step of the straight drive is :meth:`safe`."""
        n = max(math.ceil(distance / (0.5 * self.world.resolution)), 1)
        return all(self.safe(x + s * math.cos(heading), y + s * math.sin(heading))
                   for s in np.linspace(0.0, distance, n + 1))

    def sample_problem(self, rng: np.random.Generator, lo: float, hi: float, tries: int = 200):
        """(start (x, y), goal (x, y), A* path f32[L, 2], A* length m) with straight distance in [lo, hi), or None."""
        res = self.world.resolution
        for k in range(2 * tries):
            if k < tries:  # uniform pairs, kept if in the band (fine on a small map)
                s, g = self.free[rng.integers(len(self.free), size=2)]
                if not (lo <= float(np.hypot(*(s - g))) * res < hi):
                    continue
            else:  # a large map: a goal drawn among the free cells in the band around a random start
                s = self.free[rng.integers(len(self.free))]
                d = np.hypot(*(self.free - s).T) * res
                near = np.flatnonzero((d >= lo) & (d < hi))
                if near.size == 0:
                    continue
                g = self.free[near[rng.integers(near.size)]]
            found = astar(self.inflated, tuple(s), tuple(g), workspace=self.workspace)
            if math.isfinite(found.length):
                path = cell_centres(found.cells, res)
                return path[0], path[-1], path, float(found.length) * res
        return None


ACTION_SECTIONS = ((3, 4), (5, 6), (7,), (1, 2), (0,))  # per action class: the sections its direction borders
_BY_ANGLE = (4, 3, 0, 1, 2)  # action classes from -90 deg (right) to +90 deg (left)


def tangent_order(sections: np.ndarray, goal_angle: float, side: int, straight_band: float,
                  clear: float) -> list[int]:
    """The tangent rule's action classes, best first, from what the robot senses (sections f32[8], goal angle rad).

    Start at the action nearest the goal direction (straight while it is within ``straight_band``),
    then sweep towards ``side`` (+1 left, -1 right), then the other way; the open actions (the mean
    range of the sections an action's direction borders >= ``clear`` m) come first in that order.
    """
    g = float(np.clip(goal_angle, -math.pi / 2, math.pi / 2))
    if abs(goal_angle) < straight_band:
        start = 2
    else:
        start = int(np.argmin([abs(F.ACTION_ANGLES[a] - g) for a in _BY_ANGLE]))
    sweep = list(range(start, 5)) + list(range(start - 1, -1, -1)) if side >= 0 else \
        list(range(start, -1, -1)) + list(range(start + 1, 5))
    order = [_BY_ANGLE[i] for i in sweep]
    open_ = [min(float(sections[k]) for k in ACTION_SECTIONS[a]) >= clear for a in order]
    return [a for a, o in zip(order, open_) if o] + [a for a, o in zip(order, open_) if not o]


def bug_order(sections: np.ndarray, goal_angle: float, side: int, clear: float) -> list[int]:
    """The bug rule's action classes, best first, from what the robot senses (sections f32[8], goal angle rad).

    Goal behind (beyond +-90 deg): turn towards it (+-90). Else straight while straight ahead is
    open (the mean range of sections 3 and 4 >= ``clear`` m), else the open turn nearest straight on
    ``side`` (+1 left, -1 right), then on the other side; closed actions last.
    """
    if abs(goal_angle) > math.pi / 2:
        cost = np.abs(np.asarray(F.ACTION_ANGLES) - math.copysign(math.pi / 2, goal_angle))
        return [int(a) for a in np.argsort(cost, kind="stable")]
    order = [0, 1, 2, 3, 4] if side >= 0 else [0, 3, 4, 1, 2]
    open_ = [min(float(sections[k]) for k in ACTION_SECTIONS[a]) >= clear for a in order]
    return [a for a, o in zip(order, open_) if o] + [a for a, o in zip(order, open_) if not o]


def path_side(x: float, y: float, goal, aim) -> int:
    """+1 where the aim point (x, y) lies left of the straight line to ``goal`` seen from (x, y), else -1."""
    cross = (goal[0] - x) * (aim[1] - y) - (goal[1] - y) * (aim[0] - x)
    return 1 if cross >= 0 else -1


def drive_trace(planner: Planner, start, goal, path: np.ndarray, heading: float,
                rng: np.random.Generator | None = None) -> Trace:
    """The teacher's trace from ``start`` (x, y) with ``heading`` along ``path`` f32[L, 2] to ``goal``.

    With ``teacher.perturb`` > 0 (and ``rng``), a step executes a random other safe action with that
    probability while its label stays the teacher's choice, so the data shows how to recover.
    """
    t = planner.teacher
    step = t.speed * t.dt
    x, y, h = float(start[0]), float(start[1]), float(wrap_angle(heading, np))
    poses, actions, taught = [(x, y, h)], [], []
    progress, best, best_step, side = 0, 0, 0, 0
    last_turn, last_turn_step = 0.0, 0  # the sign of the last turn made and its step
    ahead = max(round(t.lookahead / planner.world.resolution), 1)
    for _ in range(t.max_steps):
        if math.hypot(goal[0] - x, goal[1] - y) < t.goal_radius:
            break
        window = path[progress:progress + 4 * ahead]
        progress += int(np.argmin(np.hypot(window[:, 0] - x, window[:, 1] - y)))
        if progress > best:
            best, best_step = progress, len(actions)
        elif len(actions) - best_step >= t.stall_steps:  # circling: keep the trace up to its last advance
            poses, actions, taught = poses[:best_step + 1], actions[:best_step], taught[:best_step]
            break
        tx, ty = path[min(progress + ahead, len(path) - 1)]
        gd = math.hypot(goal[0] - x, goal[1] - y)
        reach = min(t.goal_commit, gd) / max(gd, 1e-9)
        if t.hidden_aim == "goal":
            ks = ()  # always aim at the goal, seen or not (the nearest safe action near walls)
            tx, ty = goal[0], goal[1]
        elif t.goal_commit > 0 and planner.in_sight(x, y, x + reach * (goal[0] - x), y + reach * (goal[1] - y)):
            ks = ()  # the way towards the goal is open for goal_commit metres: aim at the goal
            tx, ty = goal[0], goal[1]
        elif t.hidden_aim == "pursuit":
            ks = (len(path),)  # the goal if in sight, else the path point lookahead metres on
        else:
            ks = (len(path), *range(8, 1, -1))
        seen = not ks  # the aim is the goal itself
        for k in ks:  # the goal itself first, then nearer path points
            cx, cy = path[min(progress + k * ahead, len(path) - 1)]
            if planner.in_sight(x, y, float(cx), float(cy)):
                tx, ty, seen = cx, cy, k == ks[0]
                break
        want = float(wrap_angle(math.atan2(ty - y, tx - x) - h, np))
        cost = np.abs(np.asarray(F.ACTION_ANGLES) - np.clip(want, -math.pi / 2, math.pi / 2))
        if abs(want) < (t.straight_band if seen or t.hidden_band <= 0 else t.hidden_band):
            cost[0] = -1.0
        order = np.argsort(cost, kind="stable")
        if t.hidden_aim == "sensed":  # the tangent rule at every step; the side from the A* path while hidden
            gang = float(wrap_angle(math.atan2(goal[1] - y, goal[0] - x) - h, np))
            side = 1 if gang >= 0 else -1
            if not planner.in_sight(x, y, float(goal[0]), float(goal[1])):
                k_aim = next((k for k in range(8, 1, -1) if planner.in_sight(
                    x, y, *(float(v) for v in path[min(progress + k * ahead, len(path) - 1)]))), 1)
                side = path_side(x, y, goal, path[min(progress + k_aim * ahead, len(path) - 1)])
            order = tangent_order(planner.sections(x, y, h), gang, side, t.straight_band, t.tangent_clear)
        elif t.hidden_aim in ("tangent", "bug"):
            if seen:  # the goal is in sight: aim at it, forget the side
                side = 0
            else:  # hidden: the sensed tangent rule, on the side the A* path goes round (chosen once)
                side = side or path_side(x, y, goal, (tx, ty))
                gang = float(wrap_angle(math.atan2(goal[1] - y, goal[0] - x) - h, np))
                sensed = planner.sections(x, y, h)
                if t.hidden_aim == "tangent":
                    order = tangent_order(sensed, gang, side, t.straight_band, t.tangent_clear)
                else:
                    order = bug_order(sensed, gang, side, t.tangent_clear)
        order = [int(a) for a in order]
        if t.no_reversal > 0 and order[0] != 0 and last_turn and len(actions) - last_turn_step <= t.no_reversal \
                and math.copysign(1, F.ACTION_ANGLES[order[0]]) != last_turn:
            order.remove(0)  # a turn back within no_reversal steps of a turn: go straight instead (if safe)
            order.insert(0, 0)
        for a in order:
            nh = float(wrap_angle(h + F.ACTION_ANGLES[a], np))
            if planner.segment_safe(x, y, nh, step):
                break
        else:
            break  # boxed in: end the trace here
        done = int(a)
        if done != 0:
            last_turn, last_turn_step = math.copysign(1, F.ACTION_ANGLES[done]), len(actions)
        if t.perturb > 0 and rng is not None and rng.random() < t.perturb:
            others = [b for b in range(F.NUM_ACTIONS) if b != a and planner.segment_safe(
                x, y, float(wrap_angle(h + F.ACTION_ANGLES[b], np)), step)]
            if others:
                done = int(others[rng.integers(len(others))])
                nh = float(wrap_angle(h + F.ACTION_ANGLES[done], np))
        x, y, h = x + step * math.cos(nh), y + step * math.sin(nh), nh
        poses.append((x, y, h))
        actions.append(done)
        taught.append(int(a))
    return Trace(np.asarray(poses, np.float32), np.asarray(actions, np.int32), np.asarray(goal, np.float32),
                 np.asarray(path, np.float32), np.asarray(taught, np.int32))


def make_traces(planner: Planner, count_samples: int, seed: int) -> list[Trace]:
    """Traces from random problems (seeded) until they hold at least ``count_samples`` steps."""
    rng = np.random.default_rng(seed)
    t = planner.teacher
    traces, total, misses = [], 0, 0
    while total < count_samples:
        problem = planner.sample_problem(rng, t.min_distance, t.max_distance)
        if problem is None:
            misses += 1
            if misses > 20:
                raise JaxnavError(f"no reachable start/goal pair {t.min_distance}-{t.max_distance} m apart on this map")
            continue
        start, goal, path, _ = problem
        tr = drive_trace(planner, start, goal, path, float(rng.uniform(-math.pi, math.pi)), rng)
        if len(tr.actions) == 0:
            continue
        traces.append(tr)
        total += len(tr.actions)
    return traces


def labels_of(trace: Trace, labels: LabelSettings) -> np.ndarray:
    """i32[T]: the labels of a trace's samples under ``labels``."""
    if labels.from_yaw:
        dyaw = np.diff(trace.poses[:, 2].astype(np.float64))
        if labels.wrap_yaw:
            dyaw = wrap_angle(dyaw, np)
        out = np.asarray(F.nearest_action(dyaw, np), np.int32)
    else:
        out = (trace.actions if trace.taught is None else trace.taught).astype(np.int32)
    if labels.lag:
        out = np.concatenate([np.zeros(labels.lag, np.int32), out[:-labels.lag]])[: len(out)]
    return out


def trace_states(sections: np.ndarray, trace: Trace, labels_seq: np.ndarray, labels: LabelSettings) -> np.ndarray:
    """f32[T, 12]: the states of a trace's samples from their section averages f32[T, 8]."""
    p = trace.poses[:-1]
    dist, ang = F.goal_terms(p[:, 0], p[:, 1], p[:, 2], trace.goal[0], trace.goal[1], labels.goal_angle, np)
    executed = labels.lag == 0 and not labels.from_yaw  # the previous input is the action the robot made
    prev = np.concatenate([[0], (trace.actions if executed else labels_seq)[:-1]])
    if labels.round_ranges:
        sections = np.round(sections)
    return np.asarray(F.assemble(sections, dist, ang, p[:, 2], prev, np), np.float32)


def scan_sections(scan_map, settings: lidar.ScanSettings, poses: np.ndarray, seed: int,
                  batch: int = 4096) -> np.ndarray:
    """f32[N, 8]: section averages of scans from poses f32[N, 3], in batches (noise keyed by ``seed``)."""
    noisy = settings.noise_std > 0 or settings.dropout > 0

    @jax.jit
    def sections(p, keys):
        if not noisy:  # every beam of the batch through one pool of lanes (equal to the per-scan cast)
            return F.section_means(lidar.scan_pool(scan_map, settings, Pose(p[:, 0], p[:, 1], p[:, 2])))

        def one(qk):
            q, k = qk
            return F.section_means(lidar.scan(scan_map, settings, Pose(q[0], q[1], q[2]), k if noisy else None))
        return jax.lax.map(one, (p, keys), batch_size=1)

    out = []
    for i in range(0, len(poses), batch):
        chunk = poses[i:i + batch]
        n = len(chunk)
        padded = np.concatenate([chunk, np.repeat(chunk[-1:], batch - n, 0)]) if len(poses) > batch else chunk
        keys = jax.random.split(jax.random.fold_in(jax.random.key(seed), i), len(padded))
        out.append(np.asarray(sections(jnp.asarray(padded), keys))[:n])
    return np.concatenate(out) if out else np.zeros((0, 8), np.float32)


def build_dataset(world: World, teacher: TeacherSettings, labels: LabelSettings, scan: lidar.ScanSettings,
                  samples: int, seed: int) -> Dataset:
    """A dataset of exactly ``samples`` samples from seeded traces on ``world``."""
    planner = Planner(world, teacher)
    traces = make_traces(planner, samples, seed)
    scan_map = lidar.prepare(world.blocked, world.resolution)
    poses = np.concatenate([tr.poses[:-1] for tr in traces])
    secs = scan_sections(scan_map, scan, poses, seed)
    states, labs, starts, i = [], [], [], 0
    for tr in traces:
        n = len(tr.actions)
        lab = labels_of(tr, labels)
        states.append(trace_states(secs[i:i + n], tr, lab, labels))
        labs.append(lab)
        starts.append(np.arange(n) == 0)
        i += n
    return Dataset(np.concatenate(states)[:samples], np.concatenate(labs)[:samples], np.concatenate(starts)[:samples])


def cached_dataset(cache_dir: str | Path | None, key: dict, make) -> Dataset:
    """``make()``'s dataset, stored in ``cache_dir`` under a hash of ``key`` (a JSON-able dict) when given."""
    if cache_dir is None:
        return make()
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    path = Path(cache_dir) / f"robot-{digest}.npz"
    if path.is_file():
        try:
            with np.load(path) as z:
                return Dataset(z["states"], z["labels"], z["trace_start"])
        except (OSError, KeyError, ValueError):
            pass  # damaged: rebuild
    ds = make()
    buf = io.BytesIO()
    np.savez(buf, states=ds.states, labels=ds.labels, trace_start=ds.trace_start)
    atomic_write_bytes(path, buf.getvalue())
    return ds
