"""Online teachers for DAgger: the planner's move at every cell of SOMEONE ELSE's trajectory.

:func:`teacher_labels` replays a trajectory (the agent's cells, in order) through the sensing of
:mod:`jaxnav.planning.knowledge`: at step ``t`` it senses at cell ``t`` (so the knowledge holds what was
sensed at cells ``0..t``), plans on that knowledge and records the planner's next move from cell ``t``.
Teachers: ``dstar-lite`` (D* Lite, :func:`dstar_labels_kernel`: its incremental repair with the start moved
along the given walk), ``replan-astar`` (its twin, a full backward A* every step; slower) and ``field`` (the
full map's distance field: it knows walls never sensed). When the walk is the planner's own, the labels are
its own moves (tested).
"""

from __future__ import annotations

import concurrent.futures
import os
from collections.abc import Sequence

import numba
import numpy as np

from jaxnav.errors import JaxnavError
from jaxnav.planning.dstar import _astar_move, _compute, astar_back, choose_move, replan_after_sensing
from jaxnav.planning.knowledge import knowledge_buffers, sense_steps
from jaxnav.sim.sensing import range_steps

TEACHERS = ("field", "dstar-lite", "replan-astar")



@numba.njit(cache=True, nogil=True)
def dstar_labels_kernel(steps, cells, count, gr, gc, out):
    """Write into ``out`` i32[count] D* Lite's move at each of ``cells[:count]`` (i32[T, 2]), the walk being
    given (not chosen): the loop of :func:`jaxnav.planning.dstar.dstar_run` with its start moved along ``cells``
    (``km`` grows by the octile distance since the last change, as in the paper), -1 where it has no move."""
    hscale = 1.0
    height, width = steps.shape[1], steps.shape[2]
    cells_n = height * width
    cell, illegal, clause, mark, queue, changed, changed_old, meta = knowledge_buffers(height, width)
    g = np.empty(cells_n)
    rhs = np.empty(cells_n)
    hk1 = np.empty(cells_n)
    hk2 = np.empty(cells_n)
    hn = np.empty(cells_n, np.int32)
    pos = np.empty(cells_n, np.int32)
    goal = gr * width + gc
    km = 0.0
    size = 0
    last_r, last_c = -1, -1
    for t in range(count):
        r, c = cells[t, 0], cells[t, 1]
        sense_steps(cell, illegal, clause, mark, queue, changed, changed_old, meta, steps[:, r, c], r, c)
        restart = t == 0 or meta[1] != 0  # first step, or the change list overflowed: plan from scratch
        size, km, last_r, last_c = replan_after_sensing(restart, illegal, changed, changed_old, meta, g, rhs, hk1, hk2,
                                                        hn, pos, size, goal, width, r, c, km, last_r, last_c, hscale)
        size, _ = _compute(illegal, g, rhs, hk1, hk2, hn, pos, size, goal, width, r, c, km, False, hscale)
        out[t] = choose_move(steps, g, r, c, width) if r * width + c != goal else -1


@numba.njit(cache=True, nogil=True)
def replan_astar_labels_kernel(steps, cells, count, gr, gc, out):
    """Write into ``out`` i32[count] the replanning-A* move at each of ``cells[:count]`` (i32[T, 2]) after
    sensing at cells 0..t; -1 where the goal is unreachable on what is known or the cell is the goal."""
    height, width = steps.shape[1], steps.shape[2]
    cells_n = height * width
    cell, illegal, clause, mark, queue, changed, changed_old, meta = knowledge_buffers(height, width)
    g = np.empty(cells_n)
    gv = np.empty(cells_n)
    pmove = np.zeros(cells_n, np.int8)
    stamp = np.zeros(cells_n, np.int32)
    hk1 = np.empty(cells_n)
    hk2 = np.empty(cells_n)
    hn = np.empty(cells_n, np.int32)
    pos = np.full(cells_n, -1, np.int32)
    goal = gr * width + gc
    base = 1
    for t in range(count):
        r, c = cells[t, 0], cells[t, 1]
        sense_steps(cell, illegal, clause, mark, queue, changed, changed_old, meta, steps[:, r, c], r, c)
        astar_back(illegal, g, pmove, stamp, base, hk1, hk2, hn, pos, goal, r, c, width, False)
        out[t] = _astar_move(steps, g, gv, pmove, stamp, base, r, c, goal, width, False)
        base += 2


def teacher_labels(name: str, blocked, cells, goal, steps=None) -> np.ndarray:
    """i32[T]: teacher ``name``'s move (0..7, -1 = none) at each of ``cells`` i32[T, 2] towards ``goal`` (row, col).

    ``field``: the optimal move of the full map's distance field (it knows every wall); ``dstar-lite``: the
    online planner on the knowledge sensed along ``cells`` up to each step. ``steps``: the map's
    :func:`jaxnav.sim.sensing.range_steps` (computed if not given).
    """
    return teacher_labels_many(name, [blocked], [cells], [goal], np.zeros(1, np.int64),
                               None if steps is None else [steps])[0]


def teacher_labels_many(name: str, maps: Sequence[np.ndarray], cells: Sequence[np.ndarray], goals, map_index,
                        steps: Sequence[np.ndarray] | None = None, workers: int | None = None) -> list[np.ndarray]:
    """:func:`teacher_labels` of N trajectories (``cells[i]`` on map ``maps[map_index[i]]`` to ``goals[i]``),
    on a thread pool; ``dstar-lite`` problems run in parallel (the kernel releases the GIL)."""
    if name not in TEACHERS:
        raise JaxnavError(f"teacher {name!r} is not one of {', '.join(TEACHERS)}")
    maps = [np.asarray(m, bool) for m in maps]
    goals = np.asarray(goals, np.int64).reshape(-1, 2)
    map_index = np.asarray(map_index, np.int64)
    cells = [np.ascontiguousarray(np.asarray(c, np.int64).reshape(-1, 2)) for c in cells]
    if not (len(cells) == len(goals) == len(map_index)):
        raise JaxnavError(f"{len(cells)} trajectories, {len(goals)} goals, {len(map_index)} map indices")
    for i, c in enumerate(cells):
        h, w = maps[map_index[i]].shape
        if len(c) and ((c < 0).any() or (c[:, 0] >= h).any() or (c[:, 1] >= w).any()):
            raise JaxnavError(f"trajectory {i}: a cell lies outside its {h}x{w} map")
    if name == "field":
        from jaxnav.planning.optimal import distance_field, field_actions

        out = []
        fields: dict[tuple[int, int, int], np.ndarray] = {}
        for i, c in enumerate(cells):
            m, key = int(map_index[i]), (int(map_index[i]), int(goals[i, 0]), int(goals[i, 1]))
            if key not in fields:
                fields[key] = distance_field(maps[m], tuple(goals[i]))
            out.append(field_actions(maps[m], fields[key], tuple(goals[i]), c).astype(np.int32) if len(c)
                       else np.zeros(0, np.int32))
        return out
    if steps is None:
        steps = [np.ascontiguousarray(range_steps(m)) for m in maps]
    out = [np.full(len(c), -1, np.int32) for c in cells]

    kernel = dstar_labels_kernel if name == "dstar-lite" else replan_astar_labels_kernel

    def one(i):
        kernel(steps[map_index[i]], cells[i], len(cells[i]), int(goals[i, 0]),
                                   int(goals[i, 1]), out[i])

    with concurrent.futures.ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
        list(pool.map(one, range(len(cells))))
    return out


__all__ = ["TEACHERS", "dstar_labels_kernel", "replan_astar_labels_kernel", "teacher_labels", "teacher_labels_many"]
