"""Slow, obvious references: the ground the fast paths are tested against.

Nothing here is fast on purpose. The tests compare every fast path with one of these,
and the benchmarks use them as baselines.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from typing import NamedTuple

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


# ---------------------------------------------------------------------------- sequential rollout


class ReferenceEpisode(NamedTuple):
    """The outcome of one scenario rolled out by :func:`rollout_one`."""

    success: bool
    collision: bool
    timeout: bool
    steps: int
    length: float  # octile length travelled (float32 sum, as in the simulator)
    cells: list  # [(row, col)] * (steps + 1): the start, then the cell after each step


def _observe_np(ranges, pos, goal, prev_action, range_cap=None) -> np.ndarray:
    """f32[11]: the observation in plain NumPy float32 (the formula of :func:`jaxnav.sim.sensing.observe`)."""
    ranges = np.asarray(ranges, np.float32)
    if range_cap is not None:
        ranges = np.minimum(ranges, np.float32(range_cap))
    dy = np.float32(goal[0] - pos[0])
    dx = np.float32(goal[1] - pos[1])
    angle = np.arctan2(dy, dx)
    distance = np.sqrt(dy * dy + dx * dx)
    return np.concatenate([ranges, np.array([angle, distance, prev_action], np.float32)])


def _budget_np(protocol, astar_steps: int) -> int:
    if protocol.budget_steps is not None:
        return int(protocol.budget_steps)
    return max(int(np.ceil(np.float32(protocol.budget_factor) * np.float32(astar_steps))), 0)


def rollout_one(init_carry, apply_np, blocked: np.ndarray, start, goal, astar_steps: int, protocol,
                max_steps: int | None = None, ranges: np.ndarray | None = None) -> ReferenceEpisode:
    """One scenario, one step at a time, in plain NumPy, under the rules of :mod:`jaxnav.sim.rules`.

    ``apply_np(carry, obs f32[11]) -> (carry, logits f32[8])``; ``blocked``: bool[H, W];
    ``ranges``: optional f32[8, H, W] range maps (else every range is a ray walk);
    ``max_steps`` cuts the budget like the batched rollout's loop length.
    """
    from jaxnav.sim.sensing import initial_prev_action

    r, c = int(start[0]), int(start[1])
    goal = (int(goal[0]), int(goal[1]))
    radius_sq = math.floor(protocol.goal_radius * protocol.goal_radius + 1e-9)
    budget = _budget_np(protocol, astar_steps)
    if max_steps is not None:
        budget = min(budget, int(max_steps))

    def reached(r, c):
        return (goal[0] - r) ** 2 + (goal[1] - c) ** 2 <= radius_sq

    carry = init_carry()
    prev = int(initial_prev_action((r, c), goal))
    cells = [(r, c)]
    steps, length = 0, np.float32(0.0)
    if reached(r, c):
        return ReferenceEpisode(True, False, False, 0, 0.0, cells)
    while steps < budget:
        here = ranges[:, r, c] if ranges is not None else ray_walk_ranges(blocked, r, c)
        obs = _observe_np(here, (r, c), goal, prev, protocol.range_cap)
        carry, logits = apply_np(carry, obs)
        logits = np.asarray(logits, np.float32)
        legal = [move_legal(blocked, r, c, k, protocol.cut_corners) for k in range(NUM_MOVES)]
        if protocol.move_rule == "masked":
            choices = [k for k in range(NUM_MOVES) if legal[k]]
            # no legal move at all: the logits are kept (the masking rule), the agent stays put
            action = max(choices, key=lambda k: (logits[k], -k)) if choices else int(np.argmax(logits))
        else:
            action = int(np.argmax(logits))
        steps += 1
        prev = action
        if not legal[action]:
            cells.append((r, c))  # the agent does not move
            if protocol.move_rule == "argmax":
                return ReferenceEpisode(False, True, False, steps, float(length), cells)
            continue  # masked with no legal move at all: stay put
        r, c = r + int(DROW[action]), c + int(DCOL[action])
        length = np.float32(length + np.float32(STEP_COST[action]))
        cells.append((r, c))
        if reached(r, c):
            return ReferenceEpisode(True, False, False, steps, float(length), cells)
    return ReferenceEpisode(False, False, True, steps, float(length), cells)


def rollout_reference(init_carry, apply_np, blocked_maps, scenarios, protocol, max_steps: int | None = None,
                      range_maps: list | None = None) -> list[ReferenceEpisode]:
    """:func:`rollout_one` on every row of ``scenarios`` (a ScenarioBatch), one after another.

    ``blocked_maps[m]``: bool[H, W] of the bank's map ``m``; ``range_maps[m]`` optional f32[8, H, W].
    """
    out = []
    for i in range(len(scenarios)):
        m = int(scenarios.map_index[i])
        out.append(rollout_one(init_carry, apply_np, blocked_maps[m], scenarios.start[i], scenarios.goal[i],
                               int(scenarios.astar_steps[i]), protocol, max_steps,
                               None if range_maps is None else range_maps[m]))
    return out


# ---------------------------------------------------------------------------- the network, in NumPy


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def _dense_np(p, x: np.ndarray) -> np.ndarray:
    y = x @ p["kernel"]
    return y + p["bias"] if "bias" in p else y


def _lstm_np(p, carry, x: np.ndarray):
    c, h = carry
    i = _sigmoid(_dense_np(p["ii"], x) + _dense_np(p["hi"], h))
    f = _sigmoid(_dense_np(p["if"], x) + _dense_np(p["hf"], h))
    g = np.tanh(_dense_np(p["ig"], x) + _dense_np(p["hg"], h))
    o = _sigmoid(_dense_np(p["io"], x) + _dense_np(p["ho"], h))
    new_c = f * c + i * g
    new_h = o * np.tanh(new_c)
    return (new_c, new_h), new_h



def _gru_np(p, h, x):
    """One Flax ``GRUCell`` step in NumPy: h'."""

    def sig(v):
        return 1.0 / (1.0 + np.exp(-v))

    r = sig(_dense_np(p["ir"], x) + h @ p["hr"]["kernel"])
    z = sig(_dense_np(p["iz"], x) + h @ p["hz"]["kernel"])
    n = np.tanh(_dense_np(p["in"], x) + r * _dense_np(p["hn"], h))
    return ((1.0 - z) * n + z * h).astype(np.float32)


# ---------------------------------------------------------------------------- the map memory, in plain Python


def memory_offset_np(obs) -> tuple[int, int]:
    """The agent's cell minus the goal's, from a raw observation f32[11] (float32 NumPy, Python rounding)."""
    angle, distance = np.float32(obs[8]), np.float32(obs[9])
    return (-int(np.round(distance * np.sin(angle))), -int(np.round(distance * np.cos(angle))))


def memory_facts_np(obs, radius: int) -> dict:
    """``{cell: FREE or BLOCKED}``: what one observation proves within ``radius`` cells, by walking each ray
    (goal-relative cells; the rules of :mod:`jaxnav.agents.memory`)."""
    free, blocked = 1, 2
    p = memory_offset_np(obs)
    facts = {p: free}

    def add(cell, state):  # facts only grow: a cell keeps the strongest claim
        facts[cell] = max(facts.get(cell, 0), state)
    for k in range(NUM_MOVES):
        dr, dc = int(DROW[k]), int(DCOL[k])
        n = int(math.floor(float(np.float32(obs[k]) / np.float32(STEP_COST[k])) + 0.01))
        for i in range(1, radius + 1):
            cell = (p[0] + i * dr, p[1] + i * dc)
            if i <= n:
                add(cell, free)
                if dr != 0 and dc != 0:  # the two side cells of a legal diagonal step are free
                    add((p[0] + (i - 1) * dr + dr, p[1] + (i - 1) * dc), free)
                    add((p[0] + (i - 1) * dr, p[1] + (i - 1) * dc + dc), free)
            elif i == n + 1 and (dr == 0 or dc == 0):
                add(cell, blocked)
    return facts


class NumpyMemory:
    """The slow twin of :mod:`jaxnav.agents.memory`: a dict from slot ``(r mod M, c mod M)`` to
    ``[the goal-relative cell it describes, state, visits]``; a slot is taken over (forgotten) when a cell of
    another tile lands on it."""

    def __init__(self, grid: int, crop: int, radius: int, visit_cap: int, goal_channel: bool = False):
        self.grid, self.crop, self.radius, self.visit_cap = grid, crop, radius, visit_cap
        self.goal_channel = goal_channel
        self.slots: dict = {}

    def _tile_key(self, cell):
        m, mask = self.grid, 15
        return ((cell[0] // m) & mask, (cell[1] // m) & mask)

    def _slot(self, cell):
        key = (cell[0] % self.grid, cell[1] % self.grid)
        entry = self.slots.get(key)
        if entry is None or self._tile_key(entry[0]) != self._tile_key(cell):
            entry = [cell, 0, 0]
            self.slots[key] = entry
        entry[0] = cell
        return entry

    def update(self, obs) -> None:
        """Sense ``obs`` (f32[11]) at the agent's cell."""
        offsets = [(i * int(DROW[k]), i * int(DCOL[k])) for k in range(NUM_MOVES) for i in range(1, self.radius + 1)]
        p = memory_offset_np(obs)
        touched = [(p[0] + a, p[1] + b) for a, b in offsets]
        for k in (1, 3, 5, 7):  # the side cells the table touches too
            dr, dc = int(DROW[k]), int(DCOL[k])
            for i in range(1, self.radius + 1):
                base = (p[0] + (i - 1) * dr, p[1] + (i - 1) * dc)
                touched += [(base[0] + dr, base[1]), (base[0], base[1] + dc)]
        for cell in [p] + touched:
            self._slot(cell)
        for cell, state in memory_facts_np(obs, self.radius).items():
            entry = self._slot(cell)
            entry[1] = max(entry[1], state)
        own = self._slot(p)
        own[2] = min(own[2] + 1, 255)

    def read(self, obs) -> np.ndarray:
        """f32[3 K^2]: known-free, known-blocked, scaled visits of the crop around the agent."""
        p = memory_offset_np(obs)
        half = self.crop // 2
        out = np.zeros((4 if self.goal_channel else 3, self.crop * self.crop), np.float32)
        for j, (a, b) in enumerate((a, b) for a in range(-half, half + 1) for b in range(-half, half + 1)):
            cell = (p[0] + a, p[1] + b)
            if self.goal_channel:
                out[3, j] = cell == (0, 0)
            entry = self.slots.get((cell[0] % self.grid, cell[1] % self.grid))
            if entry is None or self._tile_key(entry[0]) != self._tile_key(cell):
                continue
            out[0, j] = entry[1] == 1
            out[1, j] = entry[1] == 2
            out[2, j] = min(entry[2], self.visit_cap) / self.visit_cap
        return out.ravel()


def numpy_policy(cfg, params):
    """``(init_carry, apply_np)``: a plain-NumPy forward pass of ``cfg`` (a ModelConfig) with ``params``.

    ``apply_np(carry, obs f32[11]) -> (carry, logits f32[8])`` for one agent and one step, equal (to float
    rounding) to :func:`jaxnav.agents.networks.make_policy`'s ``apply``, read from the same
    :func:`~jaxnav.agents.config.layer_plan`; the carry has the Flax structure, as NumPy arrays.
    """
    import jax

    from jaxnav.agents.config import layer_plan, scale_obs_np

    cfg.validate()
    p = jax.tree_util.tree_map(lambda a: np.asarray(a, np.float32), params)
    act = {"relu": lambda x: np.maximum(x, 0.0), "tanh": np.tanh}[cfg.activation]
    plan = layer_plan(cfg)

    memory = cfg.kind.startswith("memory-")
    planner = cfg.kind.startswith("planner-")

    def init_net():
        zeros = np.zeros((cfg.hidden,), np.float32)
        return tuple((zeros, zeros) if layer.kind == "lstm" else zeros
                     for layer in plan if layer.kind in ("lstm", "gru"))

    def init_carry():
        if planner:
            w = cfg.window
            return (NumpyFieldPlanner(w.size, w.sweeps, w.border, w.unknown_cost, w.coarse), init_net())
        if memory:
            m = cfg.memory
            return (NumpyMemory(m.grid, m.crop, m.radius, m.visit_cap, m.goal_channel), init_net())
        return init_net()

    def apply_np(carry, obs):
        x = scale_obs_np(cfg, obs)
        if planner:  # the window and field are updated in place, as the memory is
            carry[0].step(obs)
            near = carry[0].neighbour_distances()
            finite = np.isfinite(near)
            best = near[finite].min() if finite.any() else np.float32(0)
            rel = np.where(finite, near - best, np.float32(cfg.field_scale))
            features = (np.minimum(rel, np.float32(cfg.field_scale)) / np.float32(cfg.field_scale)).astype(np.float32)
            net, logits = apply_net(carry[1], np.concatenate([x, features]).astype(np.float32))
            return (carry[0], net), logits
        if memory:  # the memory object is updated in place (the carry is never reused by the caller)
            carry[0].update(obs)
            x = np.concatenate([x, carry[0].read(obs)]).astype(np.float32)
            net, logits = apply_net(carry[1], x)
            return (carry[0], net), logits
        return apply_net(carry, x)

    def apply_net(carry, x):
        new_carry = []
        inp = x
        for layer in plan:
            if layer.kind == "prior":
                x = (x - p[layer.name] * inp[-layer.width:]).astype(np.float32)
            elif layer.kind == "lstm":
                layer_carry, x = _lstm_np(p[layer.name], carry[len(new_carry)], x)
                new_carry.append(layer_carry)
            elif layer.kind == "gru":
                x = _gru_np(p[layer.name], carry[len(new_carry)], x)
                new_carry.append(x)
            else:
                x = _dense_np(p[layer.name], x)
                x = act(x) if layer.activate else x
        return tuple(new_carry), x.astype(np.float32)

    return init_carry, apply_np


def bfs_component_count(free: np.ndarray) -> int:
    """4-connected components of ``free`` by plain BFS (the twin of the generators' region labelling)."""
    seen = np.zeros_like(free)
    count = 0
    for r0, c0 in zip(*np.nonzero(free)):
        if seen[r0, c0]:
            continue
        count += 1
        seen[r0, c0] = True
        queue = deque([(r0, c0)])
        while queue:
            r, c = queue.popleft()
            for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                nr, nc = r + dr, c + dc
                if 0 <= nr < free.shape[0] and 0 <= nc < free.shape[1] and free[nr, nc] and not seen[nr, nc]:
                    seen[nr, nc] = True
                    queue.append((nr, nc))
    return count


# ---------------------------------------------------------------------------- the knowledge window and its field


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
        return near, int(np.argmax(near <= near.min() + tie))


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
        move = int(np.argmax(near <= near.min() + self.TIE)) if np.isfinite(near).any() else 0
        logits = np.where(np.isfinite(near), -near, self.FLOOR).astype(np.float32)
        logits[move] += self.TIE
        return logits

    @classmethod
    def as_policy(cls, size: int, sweeps: int, border: str = "all", unknown_cost=(), coarse=None):
        """``(init_carry, apply_np)`` for :func:`rollout_one`: a fresh planner per episode."""
        def apply_np(carry, obs):
            carry.step(obs)
            return carry, carry.logits()
        return (lambda: cls(size, sweeps, border, unknown_cost, coarse)), apply_np
