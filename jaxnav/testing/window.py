"""Slow twins of the knowledge window (:mod:`jaxnav.agents.window`), its coarse level (:mod:`jaxnav.agents.coarse`)
and the field planner on it (:mod:`jaxnav.agents.field`), in goal-relative cells and blocks (dicts, no ring)."""

from __future__ import annotations

import heapq

import numpy as np

from jaxnav.moves import DCOL, DROW, NUM_MOVES, SQRT2, STEP_COST
from jaxnav.testing.memory import memory_offset_np
from jaxnav.testing.paths import octile_heuristic


def _leaving_bits(size: int) -> np.ndarray:
    """u8[M, M]: bit ``k`` where move ``k`` from the window's cell at ``[i, j]`` (offset ``(i - M/2, j - M/2)`` from
    the agent) leaves the window."""
    bits = np.zeros((size, size), np.uint8)
    for k in range(NUM_MOVES):
        out = np.ones((size, size), bool)
        dr, dc = int(DROW[k]), int(DCOL[k])
        out[max(0, -dr): size - max(0, dr), max(0, -dc): size - max(0, dc)] = False
        bits |= (out.astype(np.uint8) << np.uint8(k))
    return bits


class NumpyWindow:
    """The slow twin of :mod:`jaxnav.agents.window`, in goal-relative cells (dicts, no ring): each step forgets
    what left the window, takes the observation's facts from :func:`jaxnav.planning.knowledge.sense` on a fresh
    knowledge map of the window's own cells, and closes the clause deduction and computes the illegal bits with
    :mod:`jaxnav.planning.knowledge`'s own kernels on a crop of the window padded with one ring of unknown cells.

    ``cells()`` / ``illegal()`` are u8[M, M] in map order (index ``[i, j]`` = offset ``(i - M/2, j - M/2)``
    from the agent); ``illegal`` also sets the bits of moves leaving the window, as the device does."""

    def __init__(self, size: int):
        self.size = size
        self.cell: dict = {}  # goal-relative cell -> FREE / BLOCKED
        self.clause: set = set()  # top-left cells of the clause squares
        self.centre = (0, 0)
        self._illegal = np.zeros((size, size), np.uint8)
        self.forgotten = 0  # known cells dropped by the last update (they left the window)

    def _inside(self, q) -> bool:
        h = self.size // 2
        return -h <= q[0] - self.centre[0] < h and -h <= q[1] - self.centre[1] < h

    def _cell_of(self, i: int, j: int):
        h = self.size // 2
        return (self.centre[0] + i - h, self.centre[1] + j - h)

    def update(self, obs) -> None:
        """Sense ``obs`` (f32[11], raw) at the agent's cell."""
        from jaxnav.planning import knowledge as kn

        m = self.size
        self.centre = memory_offset_np(obs)
        known = len(self.cell)
        self.cell = {q: s for q, s in self.cell.items() if self._inside(q)}
        self.forgotten = known - len(self.cell)
        self.clause = {q for q in self.clause if self._inside(q) and self._inside((q[0] + 1, q[1] + 1))}
        fresh = kn.new_knowledge(m, m)
        kn.sense(fresh, np.asarray(obs, np.float32)[:8], m // 2, m // 2)
        for i, j in zip(*np.nonzero(fresh.cell)):
            q = self._cell_of(i, j)
            self.cell[q] = max(self.cell.get(q, 0), int(fresh.cell[i, j]))
        self.clause |= {self._cell_of(i, j) for i, j in zip(*np.nonzero(fresh.clause))}
        # the deduction and the illegal bits, by knowledge.py's kernels on the window padded with unknown cells
        buffers = list(kn.knowledge_buffers(m + 2, m + 2))
        cell, illegal, clause = buffers[0], buffers[1], buffers[2]
        for i in range(m):
            for j in range(m):
                q = self._cell_of(i, j)
                cell[i + 1, j + 1] = self.cell.get(q, 0)
                clause[i + 1, j + 1] = q in self.clause
        kn._refresh_all(*buffers)
        for i, j in zip(*np.nonzero(cell[1:-1, 1:-1])):
            self.cell[self._cell_of(i, j)] = int(cell[i + 1, j + 1])
        self._illegal = illegal[1:-1, 1:-1] | _leaving_bits(m)

    def cells(self) -> np.ndarray:
        """u8[M, M]: UNKNOWN / FREE / BLOCKED of the window's cells, map order."""
        m = self.size
        return np.array([[self.cell.get(self._cell_of(i, j), 0) for j in range(m)] for i in range(m)], np.uint8)

    def illegal(self) -> np.ndarray:
        """u8[M, M]: the known-illegal (or window-leaving) moves of the window's cells, map order."""
        return self._illegal.copy()

    def sources(self, border: str = "all", coarse=None) -> np.ndarray:
        """f64[M, M]: the field's sources (:func:`jaxnav.agents.field.sources`), map order; ``coarse``: a
        :class:`NumpyCoarse` whose field is the border condition."""
        m, h = self.size, self.size // 2
        goal = (-self.centre[0], -self.centre[1])  # the goal's offset from the agent
        near = (min(max(goal[0], -h), h - 1), min(max(goal[1], -h), h - 1))
        src = np.full((m, m), np.inf)
        for i in range(m):
            for j in range(m):
                q = self._cell_of(i, j)
                on_border = i in (0, m - 1) or j in (0, m - 1)
                if (i - h, j - h) == near or (border == "all" and on_border):
                    src[i, j] = octile_heuristic(q, (0, 0))
                    if coarse is not None and on_border and q != (0, 0) and np.isfinite(coarse.value_of(q)):
                        src[i, j] = max(src[i, j], float(coarse.value_of(q)))
        src[self.cells() == 2] = np.inf
        return src

    def cost_weights(self, unknown_cost=()) -> np.ndarray:
        """f32[M, M]: the learned cost map's weight of each cell (:func:`jaxnav.agents.field.cost_map`), map order,
        written out cell by cell: the cell's known neighbours inside the window counted, summed in float32."""
        from jaxnav.agents.field import W_MAX, W_MIN

        m = self.size
        cells = self.cells()
        w = np.ones((m, m), np.float32)
        if not unknown_cost:
            return w
        theta = np.asarray(unknown_cost, np.float32)
        for i in range(m):
            for j in range(m):
                if cells[i, j] != 0:
                    continue
                counts = [0, 0, 0, 0]  # blocked sides, blocked corners, free sides, free corners
                for k in range(NUM_MOVES):
                    ni, nj = i + int(DROW[k]), j + int(DCOL[k])
                    if 0 <= ni < m and 0 <= nj < m and cells[ni, nj] != 0:
                        counts[(0 if cells[ni, nj] == 2 else 2) + (1 if DROW[k] and DCOL[k] else 0)] += 1
                z = theta[0] + theta[1] * np.float32(counts[0])
                for f in range(1, 4):
                    z = np.float32(z + theta[f + 1] * np.float32(counts[f]))
                w[i, j] = min(max(np.float32(1.0) + z, np.float32(W_MIN)), np.float32(W_MAX))
        return w

    def field(self, border: str = "all", unknown_cost=(), coarse=None) -> np.ndarray:
        """f64[M, M]: the distance transform of the window's graph to the sources, by plain Dijkstra, map order (a
        move from cell ``u`` costs its step times ``u``'s weight, :meth:`cost_weights`; ``coarse``: as
        :meth:`sources`)."""
        m = self.size
        weight = self.cost_weights(unknown_cost).astype(np.float64)
        dist = self.sources(border, coarse)
        bits = self._illegal
        heap = [(dist[i, j], i, j) for i in range(m) for j in range(m) if np.isfinite(dist[i, j])]
        heapq.heapify(heap)
        while heap:
            d, i, j = heapq.heappop(heap)
            if d > dist[i, j]:
                continue
            for k in range(NUM_MOVES):  # the graph is symmetric: relax the neighbours that can move here
                if bits[i, j] >> k & 1:
                    continue
                ni, nj = i + int(DROW[k]), j + int(DCOL[k])
                nd = d + STEP_COST[k] * weight[ni, nj]  # the move (ni, nj) -> (i, j), priced at its start
                if nd < dist[ni, nj]:
                    dist[ni, nj] = nd
                    heapq.heappush(heap, (nd, ni, nj))
        return dist

    def move(self, border: str = "all", tie: float = 1e-3, coarse=None) -> tuple[np.ndarray, int]:
        """``(neighbour distances f64[8], move)``: the field's move from the agent's cell, lowest ``k`` within tie."""
        h = self.size // 2
        dist = self.field(border, coarse=coarse)
        near = np.full(NUM_MOVES, np.inf)
        for k in range(NUM_MOVES):
            if not self._illegal[h, h] >> k & 1:
                near[k] = STEP_COST[k] + dist[h + int(DROW[k]), h + int(DCOL[k])]
        if np.isfinite(near).any():
            return near, int(np.argmax(near <= near.min() + tie))
        return near, int(np.argmax([not self._illegal[h, h] >> k & 1 for k in range(NUM_MOVES)]))  # no path known yet


class NumpyCoarse:
    """The slow twin of :mod:`jaxnav.agents.coarse`, in goal-relative blocks (dicts, no ring): each step forgets the
    blocks that left the ring, reads the blocks wholly inside the fine window cell by cell (their known-blocked count,
    kept when larger; their least fine field value, kept when finite), and sweeps the block graph's field in float32
    written out block by block; :meth:`dijkstra` is its fixed point by plain Dijkstra. Arrays are in map order
    (``[i, j]`` = block offset ``(i - C/2, j - C/2)`` from the agent's block)."""

    def __init__(self, size: int, block: int, sweeps: int, wall_cost: float):
        self.size, self.block, self.sweeps, self.wall_cost = size, block, sweeps, wall_cost
        self.blocked: dict = {}  # goal-relative block -> known-blocked count
        self.memory: dict = {}  # goal-relative block -> f32 least fine field value when last wholly seen
        self.values: dict = {}  # goal-relative block -> f32 coarse field (absent: inf)
        self.centre = (0, 0)
        self.dist = np.full((size, size), np.inf, np.float32)

    def _block(self, i: int, j: int):
        h = self.size // 2
        return (self.centre[0] + i - h, self.centre[1] + j - h)

    def _inside(self, blk) -> bool:
        h = self.size // 2
        return -h <= blk[0] - self.centre[0] < h and -h <= blk[1] - self.centre[1] < h

    def block_of(self, q):
        return (q[0] // self.block, q[1] // self.block)

    def update(self, fine_cells: dict, fine_dist: dict, cell_centre, fine_size: int) -> None:
        """One step: recentre on the agent's block, absorb the fine window (``fine_cells``: goal-relative cell -> FREE /
        BLOCKED; ``fine_dist``: cell -> f32 fine field, both for the cells inside it), sweep."""
        b, g = self.block, fine_size // self.block
        self.centre = self.block_of(cell_centre)
        for table in (self.blocked, self.memory, self.values):
            for k in [k for k in table if not self._inside(k)]:
                del table[k]
        first = ((cell_centre[0] - fine_size // 2) // b, (cell_centre[1] - fine_size // 2) // b)
        for br in range(first[0] + 1, first[0] + g):
            for bc in range(first[1] + 1, first[1] + g):
                cells = [(br * b + i, bc * b + j) for i in range(b) for j in range(b)]
                count = sum(1 for q in cells if fine_cells.get(q, 0) == 2)
                least = min(np.float32(fine_dist.get(q, np.inf)) for q in cells)
                self.blocked[(br, bc)] = max(self.blocked.get((br, bc), 0), count)
                if np.isfinite(least):
                    self.memory[(br, bc)] = np.float32(least)
        m = self.size
        dist = np.array([[self.values.get(self._block(i, j), np.inf) for j in range(m)] for i in range(m)],
                        np.float32)
        src, weight, floor, limit = self._graph()
        for _ in range(self.sweeps):
            new = src.copy()
            for i in range(m):
                for j in range(m):
                    for k in range(NUM_MOVES):
                        ni, nj = i + int(DROW[k]), j + int(DCOL[k])
                        if 0 <= ni < m and 0 <= nj < m:
                            cand = np.float32(np.float32(STEP_COST[k]) * weight[i, j] + dist[ni, nj])
                            new[i, j] = min(new[i, j], cand)
            new = np.where(new > limit, np.float32(np.inf), new).astype(np.float32)
            dist = np.where(np.isfinite(floor) & (floor > new), floor, new).astype(np.float32)
        self.dist = dist
        self.values = {self._block(i, j): dist[i, j] for i in range(m) for j in range(m) if np.isfinite(dist[i, j])}

    def _table(self, table: dict, empty, dtype) -> np.ndarray:
        m = self.size
        return np.array([[table.get(self._block(i, j), empty) for j in range(m)] for i in range(m)], dtype)

    def counts(self) -> np.ndarray:
        """u8[C, C]: the known-blocked counts, map order."""
        return self._table(self.blocked, 0, np.uint8)

    def memories(self) -> np.ndarray:
        """f32[C, C]: the blocks' memories (inf: never wholly seen), map order."""
        return self._table(self.memory, np.inf, np.float32)

    def _graph(self):
        """``(sources f32[C, C], weights f32[C, C], floors f32[C, C], bound f32)``, map order."""
        m, b = self.size, self.block
        weight = ((np.float32(1.0) + np.float32(self.wall_cost / (b * b)) * self.counts().astype(np.float32))
                  * np.float32(b)).astype(np.float32)
        src = np.full((m, m), np.inf, np.float32)
        for i in range(m):
            for j in range(m):
                blk = self._block(i, j)
                if i in (0, m - 1) or j in (0, m - 1) or blk == (0, 0):
                    a, c = np.float32(abs(blk[0])), np.float32(abs(blk[1]))
                    src[i, j] = np.float32(b) * (max(a, c) + np.float32(SQRT2 - 1.0) * min(a, c))
        far = np.float32(abs(self.centre[0]) + abs(self.centre[1]) + m)
        limit = np.float32(b) * (np.float32(SQRT2) * far + np.float32(SQRT2 * m * m * (1.0 + self.wall_cost)))
        return src, weight, self.memories(), limit

    def dijkstra(self) -> np.ndarray:
        """f64[C, C]: the fixed point of the coarse operator (floors included) by Dijkstra, map order: a node's key is
        ``max(floor, the least source or neighbour cost)``, monotone in its argument, so the greedy order holds."""
        m = self.size
        src, weight, floor, _ = self._graph()
        floor = floor.astype(np.float64)
        dist = np.where(np.isfinite(src), np.maximum(src, np.where(np.isfinite(floor), floor, -np.inf)), np.inf)
        heap = [(dist[i, j], i, j) for i in range(m) for j in range(m) if np.isfinite(dist[i, j])]
        heapq.heapify(heap)
        done = np.zeros((m, m), bool)
        while heap:
            d, i, j = heapq.heappop(heap)
            if done[i, j] or d > dist[i, j]:
                continue
            done[i, j] = True
            for k in range(NUM_MOVES):  # every in-ring move is an edge: relax the blocks that can move here
                ni, nj = i + int(DROW[k]), j + int(DCOL[k])
                if not (0 <= ni < m and 0 <= nj < m) or done[ni, nj]:
                    continue
                nd = d + STEP_COST[k] * float(weight[ni, nj])  # the move (ni, nj) -> (i, j), priced at its start
                if np.isfinite(floor[ni, nj]):
                    nd = max(nd, floor[ni, nj])
                if nd < dist[ni, nj]:
                    dist[ni, nj] = nd
                    heapq.heappush(heap, (nd, ni, nj))
        return dist

    def value_of(self, q) -> np.float32:
        """f32: the coarse distance of cell ``q``'s block (inf when unknown)."""
        return np.float32(self.values.get(self.block_of(q), np.inf))


class NumpyFieldPlanner:
    """The slow twin of :func:`jaxnav.agents.field.field_policy` (the free-space planner on the window, the device
    teacher): a :class:`NumpyWindow` and the distance field it carries, one step at a time, in map order.

    Each step: the window senses ``obs`` (forgetting what left it), the field keeps its values on the cells still
    inside (a new cell starts at inf), then ``sweeps`` Jacobi sweeps of the Bellman operator of
    :mod:`jaxnav.agents.field` in float32, written out cell by cell (sources, edges from the window's illegal
    bits, the bound); the move is the lowest ``k`` within ``TIE`` of the least neighbour distance. ``apply(carry,
    obs) -> (carry, logits)`` for :func:`rollout_one`, with the policy's logits."""

    TIE = np.float32(1e-3)
    FLOOR = np.float32(-1e8)  # jaxnav.agents.field's: above ILLEGAL_LOGIT (-1e9), below any -distance
    ILLEGAL_FLOOR = np.float32(-5e8)  # a move the window knows illegal: below FLOOR, above ILLEGAL_LOGIT

    def __init__(self, size: int, sweeps: int, border: str = "all", unknown_cost=(), coarse=None):
        self.size, self.sweeps, self.border = size, sweeps, border
        self.unknown_cost = tuple(unknown_cost)
        self.window = NumpyWindow(size)
        self.values: dict = {}  # goal-relative cell -> f32 distance (absent: inf)
        # coarse: a jaxnav.agents.coarse.CoarseConfig (its size > 0) or None
        self.coarse = (NumpyCoarse(coarse.size, coarse.block, coarse.sweeps, coarse.wall_cost)
                       if coarse is not None and coarse.size else None)

    def _sources32(self) -> np.ndarray:
        m, h = self.size, self.size // 2
        goal = (-self.window.centre[0], -self.window.centre[1])
        near = (min(max(goal[0], -h), h - 1), min(max(goal[1], -h), h - 1))
        src = np.full((m, m), np.inf, np.float32)
        cells = self.window.cells()
        for i in range(m):
            for j in range(m):
                q = self.window._cell_of(i, j)
                on_border = self.border == "all" and (i in (0, m - 1) or j in (0, m - 1))
                if (i - h, j - h) == near or on_border:
                    a, b = np.float32(abs(q[0])), np.float32(abs(q[1]))
                    src[i, j] = max(a, b) + np.float32(SQRT2 - 1.0) * min(a, b)
                    if self.coarse is not None and on_border and q != (0, 0):
                        far = self.coarse.value_of(q)
                        if np.isfinite(far):
                            src[i, j] = max(src[i, j], far)
                if cells[i, j] == 2:
                    src[i, j] = np.inf
        return src

    def step(self, obs) -> None:
        """Sense ``obs`` (f32[11], raw) and sweep the field."""
        m = self.size
        self.window.update(obs)
        dist = np.full((m, m), np.inf, np.float32)
        for i in range(m):
            for j in range(m):
                dist[i, j] = self.values.get(self.window._cell_of(i, j), np.inf)
        if self.coarse is not None:  # the fine field as the window's shift left it (cells that left: gone)
            inside = {q: v for q, v in self.values.items() if self.window._inside(q)}
            self.coarse.update(self.window.cell, inside, self.window.centre, m)
        src = self._sources32()
        finite = src[np.isfinite(src)]
        from jaxnav.agents.field import W_MAX

        span = np.float32(SQRT2 * m * m) * (np.float32(W_MAX) if self.unknown_cost else np.float32(1.0))
        bound = np.float32(finite.max() if finite.size else 0.0) + span
        bits = self.window.illegal()
        cost = np.asarray(STEP_COST, np.float32)
        weight = self.window.cost_weights(self.unknown_cost)
        for _ in range(self.sweeps):
            new = src.copy()
            for i in range(m):
                for j in range(m):
                    for k in range(NUM_MOVES):
                        if not bits[i, j] >> k & 1:  # an edge: not known illegal, not leaving the window
                            step_cost = cost[k] if not self.unknown_cost else np.float32(cost[k] * weight[i, j])
                            new[i, j] = min(new[i, j], np.float32(step_cost + dist[i + int(DROW[k]), j + int(DCOL[k])]))
            dist = np.where(new > bound, np.float32(np.inf), new).astype(np.float32)
        self.values = {self.window._cell_of(i, j): dist[i, j] for i in range(m) for j in range(m)
                       if np.isfinite(dist[i, j])}
        self.dist = dist

    def neighbour_distances(self) -> np.ndarray:
        """f32[8]: cost plus the field at each neighbour of the agent, inf where the move is known illegal."""
        h = self.size // 2
        bits = self.window.illegal()[h, h]
        cost = np.asarray(STEP_COST, np.float32)
        return np.array([np.float32(cost[k] + self.dist[h + int(DROW[k]), h + int(DCOL[k])])
                         if not bits >> k & 1 else np.inf for k in range(NUM_MOVES)], np.float32)

    def logits(self) -> np.ndarray:
        """f32[8]: the policy's logits: minus the neighbour distances (a floor for inf), ``TIE`` added on the move."""
        near = self.neighbour_distances()
        h = self.size // 2
        open_ = np.array([not self.window.illegal()[h, h] >> k & 1 for k in range(NUM_MOVES)])
        if np.isfinite(near).any():
            move = int(np.argmax(near <= near.min() + self.TIE))
        else:  # no path known yet: the lowest move not known illegal (0 when none)
            move = int(np.argmax(open_))
        logits = np.where(np.isfinite(near), -near, np.where(open_, self.FLOOR, self.ILLEGAL_FLOOR)).astype(np.float32)
        logits[move] += self.TIE
        return logits

    @classmethod
    def as_policy(cls, size: int, sweeps: int, border: str = "all", unknown_cost=(), coarse=None):
        """``(init_carry, apply_np)`` for :func:`rollout_one`: a fresh planner per episode."""
        def apply_np(carry, obs):
            carry.step(obs)
            return carry, carry.logits()
        return (lambda: cls(size, sweeps, border, unknown_cost, coarse)), apply_np
