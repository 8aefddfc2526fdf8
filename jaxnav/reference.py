"""Slow, obvious references: the ground the fast paths are tested against.

Nothing here is fast on purpose. The tests compare every fast path with one of these,
and the benchmarks use them as baselines.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from jaxnav.moves import DCOL, DROW, NUM_MOVES, STEP_COST, SQRT2, move_legal


def ray_walk_ranges(blocked: np.ndarray, row: int, col: int) -> np.ndarray:
    """f64[8]: the eight ranges at ``(row, col)`` by walking each ray one legal move at a time."""
    out = np.zeros(NUM_MOVES)
    for k in range(NUM_MOVES):
        r, c, n = row, col, 0
        while move_legal(blocked, r, c, k):
            r, c, n = r + int(DROW[k]), c + int(DCOL[k]), n + 1
        out[k] = n * STEP_COST[k]
    return out


def octile_heuristic(a: tuple[int, int], b: tuple[int, int]) -> float:
    """Octile distance between two (row, col) cells."""
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    return max(dr, dc) - min(dr, dc) + SQRT2 * min(dr, dc)


def astar_python(blocked: np.ndarray, start, goal, weight: float = 1.0, cut_corners: bool = False):
    """Plain-Python heapq A* (8-connected, octile costs and heuristic, optional weight).

    Returns ``(length, expanded, cells)`` with ``cells`` the list of (row, col) from start
    to goal, or ``(inf, expanded, [])`` when the goal cannot be reached.
    """
    start, goal = (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1]))
    g = {start: 0.0}
    parent = {start: None}
    closed = set()
    counter = 0
    heap = [(weight * octile_heuristic(start, goal), 0, start)]
    expanded = 0
    while heap:
        _, _, cell = heapq.heappop(heap)
        if cell in closed:
            continue
        closed.add(cell)
        expanded += 1
        if cell == goal:
            cells = []
            node = cell
            while node is not None:
                cells.append(node)
                node = parent[node]
            return g[cell], expanded, cells[::-1]
        r, c = cell
        for k in range(NUM_MOVES):
            if not move_legal(blocked, r, c, k, cut_corners):
                continue
            nxt = (r + int(DROW[k]), c + int(DCOL[k]))
            if nxt in closed:
                continue
            ng = g[cell] + STEP_COST[k]
            if ng < g.get(nxt, math.inf) - 1e-12:
                g[nxt] = ng
                parent[nxt] = cell
                counter += 1
                heapq.heappush(heap, (ng + weight * octile_heuristic(nxt, goal), counter, nxt))
    return math.inf, expanded, []
