"""Slow twins of the path code: the ray walk, the octile heuristic, plain-Python heapq A* and a terrain Dijkstra
read straight from a Moving AI map's characters."""

from __future__ import annotations

import heapq
import math

import numpy as np

from jaxnav.moves import DCOL, DROW, NUM_MOVES, SQRT2, STEP_COST, move_legal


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


def terrain_dijkstra(rows, start, goal, cut_corners: bool = False) -> float:
    """The octile length of a shortest path on a Moving AI map given as its text rows (list of str), read
    straight from the characters with the format's terrain rule, or inf: ``.``, ``G``, ``S`` are land, ``W``
    water, anything else blocked; a move is legal when its destination and, for a diagonal (unless
    ``cut_corners``), both cells beside it are of the terrain class of the cell it starts on (land or
    water). Plain Dijkstra over a dict of cells; ``start``, ``goal``: (row, col)."""

    def terrain(r: int, c: int) -> str | None:
        if not (0 <= r < len(rows) and 0 <= c < len(rows[r])):
            return None
        ch = rows[r][c]
        return "land" if ch in ".GS" else "water" if ch == "W" else None

    start, goal = (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1]))
    kind = terrain(*start)
    if kind is None:
        return math.inf
    dist = {start: 0.0}
    heap = [(0.0, start)]
    done = set()
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) in done:
            continue
        done.add((r, c))
        if (r, c) == goal:
            return d
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if (dr, dc) == (0, 0) or terrain(r + dr, c + dc) != kind:
                    continue
                diagonal = dr != 0 and dc != 0
                if diagonal and not cut_corners and (terrain(r + dr, c) != kind or terrain(r, c + dc) != kind):
                    continue
                nd = d + (math.sqrt(2.0) if diagonal else 1.0)
                if nd < dist.get((r + dr, c + dc), math.inf):
                    dist[(r + dr, c + dc)] = nd
                    heapq.heappush(heap, (nd, (r + dr, c + dc)))
    return math.inf
