"""The slow twin of the map memory (:mod:`jaxnav.agents.memory`), in plain Python: what one observation proves,
and a dict of slots."""

from __future__ import annotations

import math

import numpy as np

from jaxnav.moves import DCOL, DROW, NUM_MOVES, STEP_COST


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
