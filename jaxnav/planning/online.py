"""Batches of online planning problems on the host: many problems, many maps, threads across the cores.

:data:`PLANNERS` maps a name to a Numba kernel that solves ONE problem (signature in
:mod:`jaxnav.planning.planners`). :func:`run_planner` runs one kernel over N problems of one map,
:func:`run_problems` over problems on several :class:`~jaxnav.maps.mapio.GridMap` s under a
:class:`~jaxnav.sim.rules.Protocol` (budget :func:`jaxnav.sim.rules.step_budget` of the A* step counts, success within
``protocol.goal_radius_sq``). Both return the :class:`jaxnav.sim.outcome.Outcome` the device rollout returns, so an
evaluator treats a planner like the LSTM.

Rules: a planner sees the map only through the ranges at its current cell (:func:`jaxnav.sim.sensing.range_steps`,
computed once per map) and moves only by range-legal moves (range > 0, no corner cutting) under every
protocol, also ``cut_corners=True`` ones (there a planner is merely more restricted than the rules allow).
It never collides. It stops at success, after ``budget`` moves (timeout), or early when it knows the goal
is unreachable (``gave_up``: D* Lite and the A* twin when g(start) = inf, Bug2 after a full loop around an
obstacle, any planner with no legal move); a give-up counts as a timeout (success, collision and timeout partition
the problems), ``timeout & ~gave_up`` are those whose budget ran out. Planners
aim at the goal cell; a goal radius only ends the walk earlier.

Parallelism: the kernels release the GIL (``nogil``) and allocate their own buffers, so problems run on a
thread pool (``mode="threads"``, the default; it also times each problem); ``mode="prange"`` runs them in one
``numba.prange`` loop instead, ``mode="serial"`` one after another (the baseline). ``benchmarks/planners.py``
measures the three.
"""

from __future__ import annotations

import concurrent.futures
import os
import time
from collections.abc import Sequence

import numba
import numpy as np

from jaxnav.errors import JaxnavError
from jaxnav.maps.mapio import GridMap
from jaxnav.planning.dstar import (
    dstar_kernel,
    dstar_ties_kernel,
    replan_astar_kernel,
    replan_astar_ties_kernel,
)
from jaxnav.planning.knowledge import QUEUE
from jaxnav.planning.planners import (
    GAVE_UP,
    SUCCESS,
    TIMEOUT,
    bug2_kernel,
    greedy_kernel,
    lrta_kernel,
)
from jaxnav.sim.outcome import Outcome
from jaxnav.sim.rules import Protocol, step_budget
from jaxnav.sim.sensing import range_steps

PLANNERS = {
    "greedy": greedy_kernel,
    "bug2": bug2_kernel,
    "lrta": lrta_kernel,
    "dstar-lite": dstar_kernel,
    "replan-astar": replan_astar_kernel,
    "dstar-lite-ties": dstar_ties_kernel,
    "replan-astar-ties": replan_astar_ties_kernel,
}
MODES = ("threads", "prange", "serial")


def memory_per_agent(name: str, height: int, width: int) -> int:
    """Bytes a planner allocates for one problem on an H x W map (knowledge, h table, search buffers)."""
    cells = height * width
    knowledge = 4 * cells + (4 + 4 + 1) * QUEUE + 16
    dstar, astar = knowledge + 44 * cells, knowledge + (8 + 8 + 1 + 4 + 24) * cells
    sizes = {"greedy": 0, "bug2": 0, "lrta": 4 * cells, "dstar-lite": dstar, "replan-astar": astar,
             "dstar-lite-ties": dstar, "replan-astar-ties": astar}
    if name not in sizes:
        raise JaxnavError(f"planner {name!r} is not one of {', '.join(PLANNERS)}")
    return sizes[name]


def _kernel(name: str):
    if name not in PLANNERS:
        raise JaxnavError(f"planner {name!r} is not one of {', '.join(PLANNERS)}")
    return PLANNERS[name]


_PRANGE = {}


def _prange_runner(name: str):
    """A parallel Numba loop over problems calling planner ``name`` (compiled on first use)."""
    if name not in _PRANGE:
        kernel = _kernel(name)

        @numba.njit(parallel=True)
        def run(steps_all, map_index, starts, goals, budgets, goal_r2, trials, cells, trial_lengths, out):
            for i in numba.prange(starts.shape[0]):
                s, n, length = kernel(steps_all[map_index[i]], starts[i, 0], starts[i, 1], goals[i, 0], goals[i, 1],
                                      budgets[i], goal_r2, trials, cells[i], trial_lengths[i])
                out[i, 0], out[i, 1], out[i, 2] = s, n, length

        _PRANGE[name] = run
    return _PRANGE[name]


def _check_cells(cells, what: str) -> np.ndarray:
    cells = np.asarray(cells)
    if cells.ndim != 2 or cells.shape[1] != 2:
        raise JaxnavError(f"{what} must be i32[N, 2], got shape {cells.shape}")
    return cells.astype(np.int64)


def _check_free(blocked, starts, goals, index):
    """JaxnavError naming the first problem (of ``index``) whose start or goal is a blocked cell of the map."""
    for what, cells in (("start", starts), ("goal", goals)):
        inside = (cells >= 0).all(axis=1) & (cells[:, 0] < blocked.shape[0]) & (cells[:, 1] < blocked.shape[1])
        bad = np.flatnonzero(inside & blocked[np.clip(cells[:, 0], 0, blocked.shape[0] - 1),
                                              np.clip(cells[:, 1], 0, blocked.shape[1] - 1)])
        if len(bad):
            raise JaxnavError(f"problem {index[bad[0]]}: {what} {tuple(cells[bad[0]])} is a blocked cell")


def _run(name, steps_list, map_index, starts, goals, budgets, goal_r2, record_cells, trials, mode, workers):
    """The shared core: problem i on map ``steps_list[map_index[i]]`` (each i32[8, H_m, W_m])."""
    kernel = _kernel(name)
    if mode not in MODES:
        raise JaxnavError(f"mode {mode!r} is not one of {', '.join(MODES)}")
    if int(trials) < 1 or (int(trials) > 1 and name != "lrta"):
        raise JaxnavError(f"trials must be 1 (or >= 1 for lrta), got {trials} for {name!r}")
    n = len(starts)
    for i in range(n):
        steps = steps_list[map_index[i]]
        for what, (r, c) in (("start", starts[i]), ("goal", goals[i])):
            if not (0 <= r < steps.shape[1] and 0 <= c < steps.shape[2]):
                size = f"{steps.shape[1]}x{steps.shape[2]}"
                raise JaxnavError(f"problem {i}: {what} ({r}, {c}) is outside its {size} map")
    budgets = np.maximum(np.asarray(budgets, np.int64), 0)
    longest = int(budgets.max(initial=0))
    cells = np.zeros((n, longest + 1 if record_cells else 1, 2), np.int32)
    scratch = [np.zeros((int(b) + 1, 2), np.int32) for b in budgets] if not record_cells else None
    trial_lengths = np.full((n, int(trials)), np.nan)
    out = np.zeros((n, 3))
    seconds = np.full(n, np.nan)

    def one(i):
        buf = cells[i] if record_cells else scratch[i]
        t0 = time.perf_counter()
        res = kernel(steps_list[map_index[i]], starts[i, 0], starts[i, 1], goals[i, 0], goals[i, 1],
                     budgets[i], goal_r2, int(trials), buf, trial_lengths[i])
        seconds[i] = time.perf_counter() - t0
        out[i] = res

    if mode == "serial":
        for i in range(n):
            one(i)
    elif mode == "threads":
        workers = workers or os.cpu_count() or 1
        with concurrent.futures.ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(one, range(n)))
    else:
        buf = cells if record_cells else np.zeros((n, longest + 1, 2), np.int32)
        runner = _prange_runner(name)
        runner(numba.typed.List(steps_list), np.asarray(map_index, np.int64), starts, goals, budgets, int(goal_r2),
               int(trials), buf, trial_lengths, out)
    status = out[:, 0].astype(np.int64)
    taken = out[:, 1].astype(np.int32)
    if record_cells:  # repeat the last cell after the last move
        t = np.arange(cells.shape[1])[None, :]
        last = np.minimum(t, taken[:, None])
        cells = np.take_along_axis(cells, last[:, :, None], axis=1)
    gave_up = status == GAVE_UP
    return Outcome(agent=name, success=status == SUCCESS, collision=np.zeros(n, bool),
                   timeout=(status == TIMEOUT) | gave_up, gave_up=gave_up, steps=taken, length=out[:, 2].copy(),
                   seconds=seconds, trial_lengths=trial_lengths, cells=cells if record_cells else None)


def run_planner(name: str, blocked, starts, goals, budgets, goal_radius_sq: int = 0, record_cells: bool = False,
                trials: int = 1, *, mode: str = "threads", workers: int | None = None) -> Outcome:
    """Planner ``name`` on N problems of one map ``blocked`` (bool[H, W]); ``starts``, ``goals``: i32[N, 2]
    (row, col); ``budgets``: i32[N] moves allowed; ``trials`` > 1: repeated LRTA* trials keeping h.

    The :class:`~jaxnav.sim.outcome.Outcome` has ``collision`` all False (planners move only by legal moves),
    ``gave_up`` (counted in ``timeout``), ``length`` f64[N], ``seconds`` f64[N] (each problem's wall time; NaN under
    ``mode="prange"``), ``trial_lengths`` f64[N, trials] (each LRTA* trial's length, NaN = failed; the others: trial
    0 only) and with ``record_cells`` the walks ``cells`` i32[N, max budget + 1, 2]."""
    blocked = np.asarray(blocked, bool)
    if blocked.ndim != 2 or blocked.size == 0:
        raise JaxnavError(f"blocked must be a non-empty bool[H, W] array, got shape {blocked.shape}")
    starts = _check_cells(starts, "starts")
    goals = _check_cells(goals, "goals")
    budgets = np.broadcast_to(np.asarray(budgets, np.int64), (len(starts),))
    if goals.shape != starts.shape:
        raise JaxnavError(f"starts {starts.shape} and goals {goals.shape} differ in shape")
    _check_free(blocked, starts, goals, np.arange(len(starts)))
    steps = np.ascontiguousarray(range_steps(blocked))
    return _run(name, [steps], np.zeros(len(starts), np.int64), starts, goals, budgets, int(goal_radius_sq),
                record_cells, trials, mode, workers)


def map_steps(grids: Sequence[GridMap], used=None) -> list[np.ndarray]:
    """The sensed moves i32[8, H, W] (:func:`jaxnav.sim.sensing.range_steps`) of each grid (of those in ``used``;
    the others get a 1x1 placeholder): compute once, pass to :func:`run_problems` as ``steps_list``."""
    used = range(len(grids)) if used is None else set(int(m) for m in used)
    return [np.ascontiguousarray(range_steps(g.blocked)) if m in used else np.zeros((8, 1, 1), np.int32)
            for m, g in enumerate(grids)]


def run_problems(name: str, grids: Sequence[GridMap], map_index, starts, goals, astar_steps, protocol: Protocol,
                 record_cells: bool = False, trials: int = 1, *, mode: str = "threads", workers: int | None = None,
                 steps_list: Sequence[np.ndarray] | None = None) -> Outcome:
    """Planner ``name`` on problems over several maps: problem i on ``grids[map_index[i]]`` (i32[N]), with the
    budget ``step_budget(protocol, astar_steps)`` (i32[N], -1 = unreachable: budget 0) and the protocol's goal
    radius; ``steps_list``: :func:`map_steps` of ``grids``, if already computed. The outcome is
    :func:`run_planner`'s."""
    map_index = np.asarray(map_index, np.int64)
    starts, goals = _check_cells(starts, "starts"), _check_cells(goals, "goals")
    if not (len(map_index) == len(starts) == len(goals) == len(np.asarray(astar_steps))):
        raise JaxnavError("map_index, starts, goals and astar_steps must have the same length")
    if len(map_index) and (map_index.min() < 0 or map_index.max() >= len(grids)):
        raise JaxnavError(f"map_index must lie in [0, {len(grids)}), got {map_index.min()}..{map_index.max()}")
    for m in np.unique(map_index):
        mine = np.flatnonzero(map_index == m)
        _check_free(np.asarray(grids[m].blocked, bool), starts[mine], goals[mine], mine)
    budgets = step_budget(protocol, np.asarray(astar_steps), xp=np).astype(np.int64)
    if steps_list is None:
        steps_list = map_steps(grids, map_index)
    elif len(steps_list) != len(grids):
        raise JaxnavError(f"steps_list has {len(steps_list)} maps, grids {len(grids)}")
    return _run(name, steps_list, map_index, starts, goals, budgets, protocol.goal_radius_sq, record_cells, trials,
                mode, workers)


__all__ = ["MODES", "PLANNERS", "map_steps", "memory_per_agent", "run_planner", "run_problems"]
