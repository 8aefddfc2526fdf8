"""The slow twin of the batched rollout: one scenario at a time, one step at a time, in plain NumPy, under the
rules of :mod:`jaxnav.sim.rules` (and the observation it feeds the policy)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from jaxnav.moves import DCOL, DROW, NUM_MOVES, STEP_COST, move_legal
from jaxnav.testing.paths import ray_walk_ranges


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
