"""A* and goal distance fields on the host: the ground truth of jaxnav (NumPy + Numba).

8-connected, octile costs, no corner cutting unless ``cut_corners``; :func:`astar` / :func:`solve_many` /
:func:`solve_each` (one search workspace per map, reused), :func:`distance_field` and the tie-broken optimal
moves :func:`field_action` / :func:`field_actions` / :func:`field_path`. The rules, the deterministic
tie-breaking and what "expanded" counts: ``docs/astar.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from typing import NamedTuple

import numba
import numpy as np

from jaxnav.errors import InputError
from jaxnav.moves import (
    DCOL64,
    DROW64,
    IS_DIAGONAL,
    SQRT2,
    STEP_COST,
    legal_moves_map,
    move_bits,
    move_legal,
    octile,
)

# Constants frozen into the compiled code.
_INVNORM = np.where(IS_DIAGONAL, 1.0 / SQRT2, 1.0)  # 1 / |move k|, for the angle tie-break
_G_EPS = 1e-12  # a g value is replaced only by one smaller by more than this (as in the reference)
FIELD_RTOL = 1e-9  # relative tolerance of "field[cell] == STEP_COST[k] + field[next]"
_STAMP_LIMIT = 1 << 30


class AStarResult(NamedTuple):
    """One A* search: ``length`` (inf if unreachable), ``expanded`` nodes, the path as
    ``cells`` i32[L+1, 2] (row, col) from start to goal and ``actions`` i32[L] move indices
    (both empty when unreachable)."""

    length: float
    expanded: int
    cells: np.ndarray  # i32[L+1, 2]
    actions: np.ndarray  # i32[L]


class Workspace(NamedTuple):
    """Reusable search buffers for one map: build once with :func:`make_workspace`.

    All arrays are flat over the map padded with one blocked border cell,
    ``P = (H + 2) * (W + 2)``; the search buffers are overwritten by every search.
    """

    blocked: np.ndarray  # bool[H, W], the map it was built for (another array must be equal to it)
    legal: np.ndarray  # u8[2, P]: bit k set where move k is legal; row 0 no corner cutting, row 1 cutting
    g: np.ndarray  # f64[P]
    parent_move: np.ndarray  # i8[P], the move that reached each cell
    stamp: np.ndarray  # i32[P], generation stamps (open = base, closed = base + 1)
    counter: np.ndarray  # i64[1], the current generation base
    heap_f: np.ndarray  # f64[P], heap keys: f
    heap_key: np.ndarray  # i64[P], heap keys: (seq << 32) | cell, so seq breaks f ties
    heap_pos: np.ndarray  # i32[P], the heap slot of each open cell


def _as_blocked(blocked) -> np.ndarray:
    blocked = np.asarray(blocked)
    if blocked.ndim != 2 or blocked.shape[0] == 0 or blocked.shape[1] == 0:
        raise InputError(f"blocked must be a non-empty bool[H, W] array, got shape {blocked.shape}")
    return np.ascontiguousarray(blocked, dtype=bool)


def make_workspace(blocked) -> Workspace:
    """Search buffers for ``blocked`` (bool[H, W]); pass to :func:`astar` to reuse them."""
    blocked = _as_blocked(blocked)
    legal = _legal_masks(blocked)
    n = legal.shape[1]
    # np.full writes every page now, so no search pays the first-touch page faults.
    return Workspace(
        blocked=blocked,
        legal=legal,
        g=np.full(n, np.inf),
        parent_move=np.full(n, -1, np.int8),
        stamp=np.full(n, 0, np.int32),
        counter=np.zeros(1, np.int64),
        heap_f=np.full(n, np.inf),
        heap_key=np.full(n, 0, np.int64),
        heap_pos=np.full(n, 0, np.int32),
    )


def _workspace_for(blocked, workspace: Workspace | None) -> Workspace:
    if workspace is None:
        return make_workspace(blocked)
    if blocked is not workspace.blocked and not (
        np.shape(blocked) == workspace.blocked.shape and np.array_equal(blocked, workspace.blocked)
    ):
        raise InputError("workspace was built for a different map")
    return workspace


def _cell(blocked: np.ndarray, cell, name: str) -> tuple[int, int]:
    try:
        r, c = cell
        r, c = int(r), int(c)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a (row, col) pair of integers, got {cell!r}") from None
    height, width = blocked.shape
    if not (0 <= r < height and 0 <= c < width):
        raise InputError(f"{name} (row={r}, col={c}) is outside the {height}x{width} map")
    return r, c


def check_weight(weight) -> float:
    """``weight`` as a float; InputError unless it is a finite number >= 1 (the heuristic weight rule)."""
    weight = float(weight)
    if not (weight >= 1.0 and weight < math.inf):
        raise InputError(f"weight must be a finite number >= 1, got {weight}")
    return weight


# ---------------------------------------------------------------------------------------
# Numba kernels: an indexed binary heap keyed by (f, seq), A*, Dijkstra, field actions.


def _legal_masks(blocked: np.ndarray) -> np.ndarray:
    """u8[2, (H+2)*(W+2)]: the legal-move bits (:func:`jaxnav.moves.legal_moves_map`) of every padded cell,
    row 0 without and row 1 with corner cutting (0 on the border)."""
    height, width = blocked.shape
    legal = np.zeros((2, height + 2, width + 2), np.uint8)
    for row, cut in ((0, False), (1, True)):
        legal[row, 1:-1, 1:-1] = move_bits(legal_moves_map(blocked, cut))
    return legal.reshape(2, -1)


_NODE_BITS = np.int64(0xFFFFFFFF)


@numba.njit(cache=True)
def _sift_up(hf, hk, pos, i):
    f, key = hf[i], hk[i]
    while i > 0:
        p = (i - 1) >> 1
        if f < hf[p] or (f == hf[p] and key < hk[p]):
            hf[i] = hf[p]
            hk[i] = hk[p]
            pos[hk[i] & _NODE_BITS] = i
            i = p
        else:
            break
    hf[i] = f
    hk[i] = key
    pos[key & _NODE_BITS] = i


@numba.njit(cache=True)
def _pop(hf, hk, pos, size):
    """Remove the root of a heap of ``size`` entries; return its cell."""
    top = hk[0] & _NODE_BITS
    size -= 1
    if size > 0:
        f, key = hf[size], hk[size]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= size:
                break
            if c + 1 < size and (hf[c + 1] < hf[c] or (hf[c + 1] == hf[c] and hk[c + 1] < hk[c])):
                c += 1
            if hf[c] < f or (hf[c] == f and hk[c] < key):
                hf[i] = hf[c]
                hk[i] = hk[c]
                pos[hk[i] & _NODE_BITS] = i
                i = c
            else:
                break
        hf[i] = f
        hk[i] = key
        pos[key & _NODE_BITS] = i
    return top


@numba.njit(cache=True)
def _next_base(stamp, counter):
    base = counter[0] + 2
    if base >= _STAMP_LIMIT:
        stamp[:] = 0
        base = 2
    counter[0] = base
    return base


@numba.njit(cache=True)
def _astar_kernel(legal, wp, start, goal, weight, g, pmove, stamp, counter, hf, hk, pos):
    """One A* search on padded flat indices (``legal``: u8[P] move bits); returns (length, expanded)."""
    base = _next_base(stamp, counter)
    closed = base + 1
    gr = goal // wp
    gc = goal - gr * wp
    sr = start // wp
    g[start] = 0.0
    pmove[start] = -1
    stamp[start] = base
    hf[0] = weight * octile(sr, start - sr * wp, gr, gc)
    hk[0] = start
    pos[start] = 0
    size = 1
    seq = 0
    expanded = 0
    while size > 0:
        n = _pop(hf, hk, pos, size)
        size -= 1
        stamp[n] = closed
        expanded += 1
        if n == goal:
            return g[n], expanded
        r = n // wp
        c = n - r * wp
        gn = g[n]
        bits = legal[n]
        for k in range(8):
            if not (bits >> k) & 1:
                continue
            dr = DROW64[k]
            dc = DCOL64[k]
            m = n + dr * wp + dc
            st = stamp[m]
            if st == closed:
                continue
            ng = gn + STEP_COST[k]
            if st == base:
                if not ng < g[m] - _G_EPS:
                    continue
                i = pos[m]
            else:
                stamp[m] = base
                i = size
                size += 1
            seq += 1
            g[m] = ng
            pmove[m] = k
            hf[i] = ng + weight * octile(r + dr, c + dc, gr, gc)
            hk[i] = (seq << 32) | m
            _sift_up(hf, hk, pos, i)
    return np.inf, expanded


@numba.njit(cache=True)
def _trace(pmove, wp, start, goal):
    """The path ending at ``goal`` as (cells i32[L+1, 2] unpadded (row, col), actions i32[L])."""
    count = 0
    n = goal
    while n != start:
        k = pmove[n]
        n -= DROW64[k] * wp + DCOL64[k]
        count += 1
    cells = np.empty((count + 1, 2), np.int32)
    actions = np.empty(count, np.int32)
    n = goal
    for i in range(count, -1, -1):
        r = n // wp
        cells[i, 0] = r - 1
        cells[i, 1] = n - r * wp - 1
        if i > 0:
            k = pmove[n]
            actions[i - 1] = k
            n -= DROW64[k] * wp + DCOL64[k]
    return cells, actions


@numba.njit(cache=True)
def _solve_many_kernel(legal, wp, starts, goals, weight, g, pmove, stamp, counter, hf, hk, pos):
    count = starts.shape[0]
    lengths = np.empty(count, np.float64)
    expanded = np.empty(count, np.int64)
    for i in range(count):
        s = (starts[i, 0] + 1) * wp + starts[i, 1] + 1
        t = (goals[i, 0] + 1) * wp + goals[i, 1] + 1
        lengths[i], expanded[i] = _astar_kernel(legal, wp, s, t, weight, g, pmove, stamp, counter, hf, hk, pos)
    return lengths, expanded


@numba.njit(cache=True)
def _dijkstra_kernel(legal, wp, goal, dist, stamp, hf, hk, pos):
    """Distances from every cell to ``goal`` (padded flat); ``dist`` comes in filled with inf.

    Moves are symmetric between passable cells, so the search runs forward from the goal.
    """
    dist[goal] = 0.0
    stamp[goal] = 1
    hf[0] = 0.0
    hk[0] = goal
    pos[goal] = 0
    size = 1
    seq = 0
    while size > 0:
        n = _pop(hf, hk, pos, size)
        size -= 1
        stamp[n] = 2
        dn = dist[n]
        bits = legal[n]
        for k in range(8):
            if not (bits >> k) & 1:
                continue
            m = n + DROW64[k] * wp + DCOL64[k]
            st = stamp[m]
            if st == 2:
                continue
            nd = dn + STEP_COST[k]
            if st == 1:
                if not nd < dist[m]:
                    continue
                i = pos[m]
            else:
                stamp[m] = 1
                i = size
                size += 1
            seq += 1
            dist[m] = nd
            hf[i] = nd
            hk[i] = (seq << 32) | m
            _sift_up(hf, hk, pos, i)


@numba.njit(cache=True)
def _best_move(blocked, field, r, c, gr, gc, cut_corners):
    """The tie-broken optimal move at (r, c) towards (gr, gc), or -1."""
    if r == gr and c == gc:
        return -1
    if blocked[r, c]:
        return -1
    fv = field[r, c]
    if not np.isfinite(fv):
        return -1
    tol = FIELD_RTOL * max(1.0, fv)
    drow = gr - r
    dcol = gc - c
    best = -1
    best_score = -np.inf
    for k in range(8):
        if not move_legal(blocked, r, c, k, cut_corners):
            continue
        fn = field[r + DROW64[k], c + DCOL64[k]]
        if not np.isfinite(fn) or abs(fv - (STEP_COST[k] + fn)) > tol:
            continue
        score = (DROW64[k] * drow + DCOL64[k] * dcol) * _INVNORM[k]
        if score > best_score:
            best = k
            best_score = score
    return best


@numba.njit(cache=True)
def _field_actions_kernel(blocked, field, rows, cols, gr, gc, cut_corners):
    out = np.empty(rows.shape[0], np.int32)
    for i in range(rows.shape[0]):
        out[i] = _best_move(blocked, field, rows[i], cols[i], gr, gc, cut_corners)
    return out


@numba.njit(cache=True)
def _field_path_kernel(blocked, field, sr, sc, gr, gc, cut_corners):
    """Follow the field from (sr, sc); returns (cells, actions, ok)."""
    limit = blocked.shape[0] * blocked.shape[1]
    cells = np.empty((limit + 1, 2), np.int32)
    actions = np.empty(limit, np.int32)
    r, c = sr, sc
    cells[0, 0], cells[0, 1] = r, c
    count = 0
    while not (r == gr and c == gc):
        k = _best_move(blocked, field, r, c, gr, gc, cut_corners)
        if k < 0 or count >= limit:
            return cells[: count + 1], actions[:count], False
        actions[count] = k
        r += DROW64[k]
        c += DCOL64[k]
        count += 1
        cells[count, 0], cells[count, 1] = r, c
    return cells[: count + 1].copy(), actions[:count].copy(), True


# ---------------------------------------------------------------------------------------
# Public API.

_EMPTY_CELLS = np.zeros((0, 2), np.int32)
_EMPTY_ACTIONS = np.zeros(0, np.int32)


def astar(blocked, start, goal, weight: float = 1.0, cut_corners: bool = False,
          workspace: Workspace | None = None) -> AStarResult:
    """A* from ``start`` to ``goal`` ((row, col)) on ``blocked`` (bool[H, W]); see the module doc.

    Pass ``workspace=make_workspace(blocked)`` to reuse buffers across calls on one map.
    """
    ws = _workspace_for(blocked, workspace)
    (sr, sc), (gr, gc) = _cell(ws.blocked, start, "start"), _cell(ws.blocked, goal, "goal")
    weight = check_weight(weight)
    wp = ws.blocked.shape[1] + 2
    s, t = (sr + 1) * wp + sc + 1, (gr + 1) * wp + gc + 1
    length, expanded = _astar_kernel(ws.legal[1 if cut_corners else 0], wp, s, t, weight,
                                     ws.g, ws.parent_move, ws.stamp, ws.counter,
                                     ws.heap_f, ws.heap_key, ws.heap_pos)
    if not math.isfinite(length):
        return AStarResult(math.inf, int(expanded), _EMPTY_CELLS.copy(), _EMPTY_ACTIONS.copy())
    cells, actions = _trace(ws.parent_move, wp, s, t)
    return AStarResult(float(length), int(expanded), cells, actions)


def _cells_array(blocked: np.ndarray, cells, name: str) -> np.ndarray:
    cells = np.asarray(cells)
    if cells.ndim != 2 or cells.shape[1] != 2:
        raise InputError(f"{name} must be an i32[N, 2] array of (row, col), got shape {cells.shape}")
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    height, width = blocked.shape
    bad = np.flatnonzero((cells[:, 0] < 0) | (cells[:, 0] >= height) | (cells[:, 1] < 0) | (cells[:, 1] >= width))
    if bad.size:
        r, c = cells[bad[0]]
        raise InputError(f"{name}[{bad[0]}] (row={r}, col={c}) is outside the {height}x{width} map")
    return cells


def solve_many(blocked, starts, goals, weight: float = 1.0, cut_corners: bool = False,
               workspace: Workspace | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Lengths f64[N] (inf if unreachable) and nodes expanded i64[N] of N A* problems on one map.

    ``starts``, ``goals``: i32[N, 2] (row, col). One compiled loop, buffers reused, no paths.
    """
    ws = _workspace_for(blocked, workspace)
    starts = _cells_array(ws.blocked, starts, "starts")
    goals = _cells_array(ws.blocked, goals, "goals")
    if starts.shape != goals.shape:
        raise InputError(f"starts {starts.shape} and goals {goals.shape} differ in shape")
    return _solve_many_kernel(ws.legal[1 if cut_corners else 0], ws.blocked.shape[1] + 2, starts, goals,
                              check_weight(weight), ws.g, ws.parent_move, ws.stamp, ws.counter,
                              ws.heap_f, ws.heap_key, ws.heap_pos)


def solve_each(maps: Sequence[np.ndarray], map_index, starts, goals, weight: float = 1.0,
               cut_corners: bool = False) -> Iterator[tuple[AStarResult, float]]:
    """A* on problem ``i`` = (``maps[map_index[i]]``, ``starts[i]``, ``goals[i]``), in order, lazily.

    ``maps``: bool[H_m, W_m] per map; ``map_index``: i32[N]; ``starts``, ``goals``: i32[N, 2]. One
    :class:`Workspace` per map, built when the map is first needed and reused. Yields
    ``(result, seconds)``, ``seconds`` timing the search alone (not the workspace).
    """
    workspaces: dict[int, Workspace] = {}
    for m, start, goal in zip(np.asarray(map_index).tolist(), starts, goals):
        ws = workspaces.get(m)
        if ws is None:
            ws = workspaces[m] = make_workspace(maps[m])
        t0 = time.perf_counter()
        res = astar(ws.blocked, start, goal, weight, cut_corners, workspace=ws)
        yield res, time.perf_counter() - t0


def step_counts(maps: Sequence[np.ndarray], map_index, starts, goals) -> np.ndarray:
    """i32[N]: moves of the optimal A* path (no corner cutting) of each problem of :func:`solve_each`; -1 if none."""
    return np.array([len(res.actions) if math.isfinite(res.length) else -1
                     for res, _ in solve_each(maps, map_index, starts, goals)], dtype=np.int32).reshape(-1)


def distance_field(blocked, goal, cut_corners: bool = False) -> np.ndarray:
    """f64[H, W]: the exact octile distance from every cell to ``goal`` (inf: unreachable or blocked)."""
    blocked = _as_blocked(blocked)
    gr, gc = _cell(blocked, goal, "goal")
    height, width = blocked.shape
    wp = width + 2
    dist = np.full((height + 2) * wp, np.inf)
    if not blocked[gr, gc]:
        legal = _legal_masks(blocked)[1 if cut_corners else 0]
        n = legal.shape[0]
        _dijkstra_kernel(legal, wp, (gr + 1) * wp + gc + 1, dist, np.zeros(n, np.int8),
                         np.empty(n, np.float64), np.empty(n, np.int64), np.empty(n, np.int32))
    return dist.reshape(height + 2, wp)[1:-1, 1:-1].copy()


def _check_field(blocked: np.ndarray, field) -> np.ndarray:
    field = np.ascontiguousarray(field, dtype=np.float64)
    if field.shape != blocked.shape:
        raise InputError(f"field shape {field.shape} differs from map shape {blocked.shape}")
    return field


def field_action(blocked, field, cell, goal, cut_corners: bool = False) -> int:
    """The tie-broken optimal move (0..7) at ``cell`` following ``field`` to ``goal``; -1 if none."""
    blocked = _as_blocked(blocked)
    field = _check_field(blocked, field)
    r, c = _cell(blocked, cell, "cell")
    gr, gc = _cell(blocked, goal, "goal")
    return int(_best_move(blocked, field, r, c, gr, gc, bool(cut_corners)))


def field_actions(blocked, field, goal, cells=None, cut_corners: bool = False) -> np.ndarray:
    """The move of :func:`field_action` at every cell (i32[H, W]) or at ``cells`` i32[M, 2] (i32[M])."""
    blocked = _as_blocked(blocked)
    field = _check_field(blocked, field)
    gr, gc = _cell(blocked, goal, "goal")
    if cells is None:
        height, width = blocked.shape
        rows, cols = np.divmod(np.arange(height * width, dtype=np.int64), width)
        out = _field_actions_kernel(blocked, field, rows, cols, gr, gc, bool(cut_corners))
        return out.reshape(height, width)
    cells = _cells_array(blocked, cells, "cells")
    return _field_actions_kernel(blocked, field, np.ascontiguousarray(cells[:, 0]),
                                 np.ascontiguousarray(cells[:, 1]), gr, gc, bool(cut_corners))


def field_path(blocked, field, start, goal, cut_corners: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Follow :func:`field_action` from ``start`` to ``goal``: (cells i32[L+1, 2], actions i32[L]).

    Both empty when the goal is unreachable from ``start``; ValueError if ``field`` does not
    lead to ``goal`` (not a distance field for this goal and move rule).
    """
    blocked = _as_blocked(blocked)
    field = _check_field(blocked, field)
    sr, sc = _cell(blocked, start, "start")
    gr, gc = _cell(blocked, goal, "goal")
    if (sr, sc) != (gr, gc) and (blocked[sr, sc] or not math.isfinite(field[sr, sc])):
        return _EMPTY_CELLS.copy(), _EMPTY_ACTIONS.copy()
    cells, actions, ok = _field_path_kernel(blocked, field, sr, sc, gr, gc, bool(cut_corners))
    if not ok:
        r, c = cells[-1]
        raise InputError(f"field has no optimal move at (row={r}, col={c}): not a distance field to {goal}")
    return cells, actions


def path_length(actions) -> float:
    """The octile length of a sequence of moves (i32[L]), summed in path order."""
    total = 0.0
    for k in np.asarray(actions).tolist():
        total += float(STEP_COST[k])
    return total


# ---------------------------------------------------------------------------------------
# Checking scenario files (the library half of ``python -m jaxnav.astar``).

MISMATCH_RTOL = 1e-5  # a mismatch: |ours - listed| > the tolerance of :func:`listed_tolerance`
_ROUNDING_SLACK = 1e-9  # float slack on top of half a unit of a listed length's last digit
_CHUNK = 1000  # problems per compiled call, for the progress bar
_SHOW_MISMATCHES = 5
TOLERANCE_RULE = (f"|ours - listed| <= max({MISMATCH_RTOL:g} * max(1, listed), half a unit of the listed "
                  "length's last digit)")


def listed_tolerance(listed, precision=None) -> np.ndarray:
    """f64[N]: how far a length may be from ``listed`` (f64[N]) and still match it: ``MISMATCH_RTOL`` relative
    (at least 1 unit), or, when wider, the rounding of the listed digits (``precision``: f64[N], half a unit of
    each length's last written digit, e.g. 0.005 for ``1.41``; None: none)."""
    listed = np.asarray(listed, np.float64)
    tol = MISMATCH_RTOL * np.maximum(1.0, listed)
    if precision is not None:
        tol = np.maximum(tol, np.asarray(precision, np.float64) + _ROUNDING_SLACK)
    return tol


def spread_indices(count: int, limit: int | None) -> np.ndarray:
    """i64[min(count, limit)]: ``limit`` indices spread evenly over ``range(count)`` (all if None)."""
    if limit is None or limit >= count:
        return np.arange(count, dtype=np.int64)
    return (np.arange(limit, dtype=np.int64) * count) // limit


def _terrain_classes(grid, scen) -> list[tuple[bool, np.ndarray, np.ndarray]]:
    """``[(water?, blocked grid of that terrain class, the rows of scen that start on it)]``: land
    (``grid.blocked``) and, on a map with water (``grid.water``: bool[H, W] or None), water (every non-water
    cell blocked: a move and the cells beside a diagonal stay on water)."""
    water = getattr(grid, "water", None)
    if water is None:
        return [(False, grid.blocked, np.arange(len(scen)))]
    on_water = water[scen.start[:, 0], scen.start[:, 1]]
    return [(w, b, rows) for w, b, rows in ((False, grid.blocked, np.flatnonzero(~on_water)),
                                            (True, ~water, np.flatnonzero(on_water))) if rows.size]


def check_scenarios(grid, scen, weight: float = 1.0, max_problems: int | None = None,
                    progress=None) -> dict:
    """Solve (an even sample of) ``scen`` on ``grid`` and compare with the listed lengths.

    A problem that starts on water (``grid.water``) is solved on the water cells only, a land problem on
    ``grid.blocked`` (``docs/astar.md``, terrain). Lengths match within :func:`listed_tolerance`. With
    ``weight > 1`` a longer path is expected and counted as ``suboptimal``; only a path shorter than
    listed (or none) is a mismatch. Returns a JSON-ready dict.
    """
    index = spread_indices(len(scen), max_problems)
    scen = scen.take(index)
    lengths = np.empty(len(scen))
    expanded = np.empty(len(scen), np.int64)
    seconds = cpu_seconds = 0.0
    classes = _terrain_classes(grid, scen)
    for _, blocked, rows in classes:
        ws = make_workspace(blocked)
        for lo in range(0, rows.size, _CHUNK):
            part = rows[lo:lo + _CHUNK]
            t0, c0 = time.perf_counter(), time.process_time()
            lengths[part], expanded[part] = solve_many(blocked, scen.start[part], scen.goal[part], weight,
                                                       workspace=ws)
            seconds += time.perf_counter() - t0
            cpu_seconds += time.process_time() - c0
            if progress is not None:
                progress(part.size)
    listed = scen.optimal
    finite = np.isfinite(lengths)
    error = np.where(finite, lengths - listed, np.inf)
    tol = listed_tolerance(listed, scen.precision)
    if weight == 1.0:
        bad = ~finite | (np.abs(error) > tol)
    else:
        bad = ~finite | (error < -tol)
    suboptimal = finite & (error > tol)
    count = len(scen)
    return {
        "file": scen.path,
        "map": grid.name,
        "problems": count,
        "on_water": int(sum(rows.size for is_water, _, rows in classes if is_water)),
        "mismatches": int(bad.sum()),
        "unreachable": int((~finite).sum()),
        "suboptimal": int(suboptimal.sum()) if weight != 1.0 else 0,
        "max_abs_error": float(np.abs(error[finite]).max()) if finite.any() else 0.0,
        "seconds": seconds,
        "cpu_seconds": cpu_seconds,
        "mean_seconds_per_path": seconds / count,
        "mean_expanded": float(expanded.mean()),
        "first_mismatches": [
            {"line": int(scen.lines[j]), "ours": float(lengths[j]), "listed": float(listed[j])}
            for j in np.flatnonzero(bad)[:_SHOW_MISMATCHES]
        ],
    }
