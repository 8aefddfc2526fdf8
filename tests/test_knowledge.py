"""The knowledge map against a slow reference written from its definition, and the reference against
brute force: the facts implied by a set of observations on every map of a tiny size."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from jaxnav.moves import DCOL, DROW, IS_DIAGONAL
from jaxnav.planning.knowledge import (
    BLOCKED,
    FREE,
    UNKNOWN,
    new_knowledge,
    ranges_to_steps,
    sense,
)
from jaxnav.sim.sensing import legal_moves_map, range_maps, range_steps


def reference_knowledge(shape, observations):
    """(cell u8[H, W], illegal u8[H, W]) implied by ``observations`` [(r, c, steps i32[8])], straight from
    the module docstring's rules, in plain Python."""
    height, width = shape

    def inside(r, c):
        return 0 <= r < height and 0 <= c < width

    free, stops, clauses = set(), set(), set()
    for r, c, steps in observations:
        free.add((r, c))
        for k in range(8):
            dr, dc = int(DROW[k]), int(DCOL[k])
            pr, pc = r, c
            for _ in range(int(steps[k])):
                if IS_DIAGONAL[k]:
                    free.update({(pr + dr, pc), (pr, pc + dc)})
                pr, pc = pr + dr, pc + dc
                free.add((pr, pc))
            qr, qc = pr + dr, pc + dc
            if not IS_DIAGONAL[k]:
                if inside(qr, qc):
                    stops.add((qr, qc))
            else:
                sr, sc = min(pr, qr), min(pc, qc)
                if inside(sr, sc) and inside(sr + 1, sc + 1):
                    clauses.add((sr, sc))

    def square(sr, sc):
        return {(sr + a, sc + b) for a in range(2) for b in range(2)}

    blocked = set(stops)
    for sr, sc in clauses:
        rest = square(sr, sc) - free
        if len(rest) == 1:
            blocked |= rest
    cell = np.zeros(shape, np.uint8)
    for r, c in free:
        cell[r, c] = FREE
    for r, c in blocked:
        cell[r, c] = BLOCKED

    def square_not_free(sr, sc):
        if not (inside(sr, sc) and inside(sr + 1, sc + 1)):
            return True
        q = square(sr, sc)
        return bool(q & blocked) or any((square(a, b) - free) <= q for a, b in clauses)

    illegal = np.zeros(shape, np.uint8)
    for r in range(height):
        for c in range(width):
            if (r, c) in blocked:
                illegal[r, c] = 0xFF
                continue
            for k in range(8):
                nr, nc = r + int(DROW[k]), c + int(DCOL[k])
                if IS_DIAGONAL[k]:
                    bad = square_not_free(min(r, nr), min(c, nc))
                else:
                    bad = not inside(nr, nc) or (nr, nc) in blocked
                illegal[r, c] |= int(bad) << k
    return cell, illegal


def _observe(blocked, cells):
    steps = range_steps(blocked)
    return [(r, c, steps[:, r, c]) for r, c in cells]


def test_reference_is_exactly_what_is_implied_by_brute_force():
    """Over all 2^12 maps of 3x4: a fact is marked iff it holds on every map with the same observations."""
    shape = (3, 4)
    maps = np.array([np.array(bits, bool).reshape(shape) for bits in itertools.product([0, 1], repeat=12)])
    steps = np.array([range_steps(m) for m in maps])  # [M, 8, H, W]
    legal = np.array([legal_moves_map(m) for m in maps])  # [M, 8, H, W]
    rng = np.random.default_rng(0)
    checked = 0
    for _trial in range(60):
        truth = int(rng.integers(len(maps)))
        free_cells = np.argwhere(~maps[truth])
        if len(free_cells) == 0:
            continue
        pick = free_cells[rng.choice(len(free_cells), size=min(len(free_cells), int(rng.integers(1, 4))),
                                     replace=False)]
        consistent = np.ones(len(maps), bool)
        for r, c in pick:
            consistent &= ~maps[:, r, c] & np.all(steps[:, :, r, c] == steps[truth][:, r, c], axis=1)
        world = maps[consistent]
        cell, illegal = reference_knowledge(shape, _observe(maps[truth], [tuple(p) for p in pick]))
        np.testing.assert_array_equal(cell == FREE, np.all(~world, axis=0))
        np.testing.assert_array_equal(cell == BLOCKED, np.all(world, axis=0))
        implied_illegal = np.all(~legal[consistent], axis=0)  # bool[8, H, W]
        bits = (illegal[None] >> np.arange(8)[:, None, None]) & 1
        np.testing.assert_array_equal(bits.astype(bool), implied_illegal)
        checked += 1
    assert checked > 40


@pytest.mark.parametrize("seed", range(6))
def test_sense_equals_reference_on_random_walks(seed):
    rng = np.random.default_rng(seed)
    height, width = int(rng.integers(4, 14)), int(rng.integers(4, 14))
    blocked = rng.random((height, width)) < rng.uniform(0.1, 0.45)
    ranges = range_maps(blocked)
    free = np.argwhere(~blocked)
    know = new_knowledge(height, width)
    cells = []
    for _ in range(25):
        r, c = free[rng.integers(len(free))]
        cells.append((int(r), int(c)))
        sense(know, ranges[:, r, c], int(r), int(c))
        cell, illegal = reference_knowledge(blocked.shape, _observe(blocked, cells))
        np.testing.assert_array_equal(know.cell, cell)
        np.testing.assert_array_equal(know.illegal, illegal)
    # everything marked is true of the map
    assert not np.any(blocked[know.cell == FREE]) and np.all(blocked[know.cell == BLOCKED])
    legal = legal_moves_map(blocked)
    bits = ((know.illegal[None] >> np.arange(8)[:, None, None]) & 1).astype(bool)
    assert not np.any(bits & legal)
    r, c = cells[-1]
    np.testing.assert_array_equal(bits[:, r, c], ranges[:, r, c] == 0)


def test_sense_overflow_falls_back_to_a_full_refresh():
    rng = np.random.default_rng(3)
    blocked = rng.random((20, 20)) < 0.2
    ranges = range_maps(blocked)
    free = [tuple(map(int, p)) for p in np.argwhere(~blocked)[:10]]
    small = new_knowledge(20, 20, queue=4)
    for r, c in free:
        sense(small, ranges[:, r, c], r, c)
    cell, illegal = reference_knowledge(blocked.shape, _observe(blocked, free))
    np.testing.assert_array_equal(small.cell, cell)
    np.testing.assert_array_equal(small.illegal, illegal)
    assert small.meta[1] == 1 and not small.mark.any()


def test_ranges_to_steps_round_trip():
    blocked = np.zeros((5, 7), bool)
    np.testing.assert_array_equal(ranges_to_steps(range_maps(blocked)[:, 2, 3]), range_steps(blocked)[:, 2, 3])
    assert UNKNOWN == 0
