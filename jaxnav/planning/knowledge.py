"""What an agent learns from its eight ranges: the knowledge map, defined once (host side, Numba).

Sensing (:mod:`jaxnav.sim.sensing`): at a free cell ``p`` range ``k`` is ``n_k * step_k`` with ``n_k``
the number of consecutive *legal* moves ``k`` (no corner cutting). A diagonal move is legal iff the
four cells of its 2x2 square (origin, destination and the two side cells) are all inside the map and
free; the four diagonal moves inside one square (two diagonals, both ways) are therefore legal or
illegal together. An orthogonal move is legal iff origin and destination are inside and free.

The observation ``(p, n_0 .. n_7)`` says exactly this (``p_i = p + i * d_k``):

1. ``p`` and the ray cells ``p_1 .. p_n`` are free;
2. on a diagonal ray the two side cells of every successful step ``p_{i-1} -> p_i`` are free;
3. the stopping move ``p_n -> p_{n+1}`` is illegal. Orthogonal: ``p_{n+1}`` is blocked or off the map
   (if inside, it is marked BLOCKED). Diagonal: *at least one* of ``p_{n+1}`` and the two side cells
   is blocked or off the map (``p_n`` itself is free). Nothing says which: the square is recorded as a
   *clause* ("not all four free"); a square partly off the map needs no clause.

Nothing else is implied, and from a set of observations the implied facts are exactly (``F`` = the
free cells of 1-2; every constraint is "at least one of these cells is blocked", so setting every
unknown cell blocked is always consistent, which gives the "only if" directions):

- a cell is BLOCKED iff it is an orthogonal stop cell, or it is the only non-free cell of a clause
  square (the diagonal deduction sharpens only when the other cells are known free, e.g. by the
  orthogonal rays of the same cell when ``n = 0``);
- a square is *known not all free* iff it is partly off the map, holds a BLOCKED cell, has a clause,
  or an edge-neighbouring square has a clause and its two cells outside this square are free (its
  clause can then only be satisfied inside this square);
- move ``k`` from cell ``c`` is *known illegal* iff ``c`` is BLOCKED, or (orthogonal) the destination
  is off the map or BLOCKED, or (diagonal) its square is known not all free.

:class:`Knowledge` stores per cell the state (UNKNOWN / FREE / BLOCKED, u8[H, W]), the bitmask of
known-illegal moves (u8[H, W], bit ``k``; 0xFF on BLOCKED cells) and the clause flags (u8[H, W],
indexed by the square's top-left cell), plus scratch buffers; moves leaving the map are known
illegal from the start. At the agent's own cell the illegal
bits after :func:`sense` are exactly ``ranges == 0``. Known facts only ever grow, so a planner's edge
set (the moves not known illegal, unknown cells assumed free) only ever shrinks. :func:`sense`
updates in place and lists the cells whose illegal bits changed (``changed`` / ``changed_old``;
``meta[1] = 1`` when that list overflowed: the caller must then rebuild from the whole map).
Memory: 4 bytes per cell plus ``9 * QUEUE`` bytes of buffers (about 1.07 MB for 512x512).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from jaxnav.errors import JaxnavError
from jaxnav.moves import DCOL64, DROW64, IS_DIAGONAL, NUM_MOVES, STEP_COST

UNKNOWN, FREE, BLOCKED = 0, 1, 2
QUEUE = 8192  # scratch entries per agent; beyond, a sense falls back to a whole-map refresh



class Knowledge(NamedTuple):
    """One agent's knowledge map (see the module docstring); build with :func:`new_knowledge`."""

    cell: np.ndarray  # u8[H, W]: UNKNOWN / FREE / BLOCKED
    illegal: np.ndarray  # u8[H, W]: bit k = move k known illegal from this cell
    clause: np.ndarray  # u8[H, W]: 1 = the square with this top-left cell is known not all free by a stop
    mark: np.ndarray  # u8[H, W]: scratch, zero between calls
    queue: np.ndarray  # i32[QUEUE]: scratch, cells changed during a sense
    changed: np.ndarray  # i32[QUEUE]: flat cells whose illegal bits changed in the last sense
    changed_old: np.ndarray  # u8[QUEUE]: their bits before it
    meta: np.ndarray  # i64[2]: [number of changed entries, 1 if the changed list overflowed]

    def nbytes(self) -> int:
        """Bytes held by the arrays."""
        return int(sum(a.nbytes for a in self))


def new_knowledge(height: int, width: int, queue: int = QUEUE) -> Knowledge:
    """An empty knowledge map for an H x W grid (everything unknown)."""
    if height < 1 or width < 1:
        raise JaxnavError(f"knowledge map needs a positive size, got {height}x{width}")

    def zeros():
        return np.zeros((height, width), np.uint8)

    know = Knowledge(zeros(), zeros(), zeros(), zeros(), np.zeros(queue, np.int32), np.zeros(queue, np.int32),
                     np.zeros(queue, np.uint8), np.zeros(2, np.int64))
    reset_knowledge(*know)
    return know


@numba.njit(cache=True, nogil=True)
def square_known_not_free(cell, clause, sr, sc):
    """Whether the 2x2 square with top-left (sr, sc) is known not all free."""
    height, width = cell.shape
    if sr < 0 or sc < 0 or sr + 1 >= height or sc + 1 >= width:
        return True
    if clause[sr, sc]:
        return True
    for a in range(2):
        for b in range(2):
            if cell[sr + a, sc + b] == BLOCKED:
                return True
    # an edge neighbour's clause whose two outer cells are free
    if sr - 1 >= 0 and clause[sr - 1, sc] and cell[sr - 1, sc] == FREE and cell[sr - 1, sc + 1] == FREE:
        return True
    if sr + 2 < height and clause[sr + 1, sc] and cell[sr + 2, sc] == FREE and cell[sr + 2, sc + 1] == FREE:
        return True
    if sc - 1 >= 0 and clause[sr, sc - 1] and cell[sr, sc - 1] == FREE and cell[sr + 1, sc - 1] == FREE:
        return True
    if sc + 2 < width and clause[sr, sc + 1] and cell[sr, sc + 2] == FREE and cell[sr + 1, sc + 2] == FREE:
        return True
    return False


@numba.njit(cache=True, nogil=True)
def illegal_bits(cell, clause, r, c):
    """u8: the known-illegal moves from (r, c) by the definition (0xFF on a BLOCKED cell)."""
    height, width = cell.shape
    if cell[r, c] == BLOCKED:
        return np.uint8(0xFF)
    bits = 0
    for k in range(8):
        nr, nc = r + DROW64[k], c + DCOL64[k]
        if IS_DIAGONAL[k]:
            if square_known_not_free(cell, clause, min(r, nr), min(c, nc)):
                bits |= 1 << k
        elif nr < 0 or nc < 0 or nr >= height or nc >= width or cell[nr, nc] == BLOCKED:
            bits |= 1 << k
    return np.uint8(bits)


@numba.njit(cache=True, nogil=True)
def _push(mark, queue, n, r, c, width):
    """Queue cell (r, c) once; returns the new count (may exceed the queue: overflow)."""
    if mark[r, c] == 0:
        mark[r, c] = 1
        if n < queue.shape[0]:
            queue[n] = r * width + c
        n += 1
    return n


@numba.njit(cache=True, nogil=True)
def _set_state(cell, mark, queue, n, r, c, state):
    """Give (r, c) ``state`` (FREE or BLOCKED) and queue it if that is new."""
    height, width = cell.shape
    if r < 0 or c < 0 or r >= height or c >= width or cell[r, c] == state:
        return n
    if cell[r, c] != UNKNOWN:
        raise ValueError("inconsistent observation: a cell sensed both free and blocked")
    cell[r, c] = state
    return _push(mark, queue, n, r, c, width)


@numba.njit(cache=True, nogil=True)
def _close_square(cell, clause, mark, queue, n, sr, sc):
    """The clause deduction on one square: its only non-free cell is blocked."""
    height, width = cell.shape
    if sr < 0 or sc < 0 or sr + 1 >= height or sc + 1 >= width or not clause[sr, sc]:
        return n
    count, br, bc = 0, -1, -1
    for a in range(2):
        for b in range(2):
            if cell[sr + a, sc + b] != FREE:
                count += 1
                br, bc = sr + a, sc + b
    if count == 1 and cell[br, bc] == UNKNOWN:
        n = _set_state(cell, mark, queue, n, br, bc, BLOCKED)
    return n


@numba.njit(cache=True, nogil=True)
def _record(illegal, changed, changed_old, meta, r, c, bits, width):
    if illegal[r, c] != bits:
        m = meta[0]
        if m < changed.shape[0]:
            changed[m] = r * width + c
            changed_old[m] = illegal[r, c]
            meta[0] = m + 1
        else:
            meta[1] = 1
        illegal[r, c] = bits


@numba.njit(cache=True, nogil=True)
def knowledge_buffers(height, width):
    """A fresh knowledge map of an H x W map and its work buffers, in :func:`sense_steps`' argument order."""
    cell = np.empty((height, width), np.uint8)
    illegal = np.empty((height, width), np.uint8)
    clause = np.empty((height, width), np.uint8)
    mark = np.empty((height, width), np.uint8)
    queue = np.empty(QUEUE, np.int32)
    changed = np.empty(QUEUE, np.int32)
    changed_old = np.empty(QUEUE, np.uint8)
    meta = np.zeros(2, np.int64)
    reset_knowledge(cell, illegal, clause, mark, queue, changed, changed_old, meta)
    return cell, illegal, clause, mark, queue, changed, changed_old, meta


@numba.njit(cache=True, nogil=True)
def _refresh_all(cell, illegal, clause, mark, queue, changed, changed_old, meta):
    """Recompute every square's clause and every cell's illegal bits (after a change-queue overflow)."""
    height, width = cell.shape
    for sr in range(height - 1):
        for sc in range(width - 1):
            _close_square(cell, clause, mark, queue, queue.shape[0] + 1, sr, sc)
    for rr in range(height):
        for cc in range(width):
            mark[rr, cc] = 0
            _record(illegal, changed, changed_old, meta, rr, cc, illegal_bits(cell, clause, rr, cc), width)
    meta[1] = 1


@numba.njit(cache=True, nogil=True)
def sense_steps(cell, illegal, clause, mark, queue, changed, changed_old, meta, steps8, r, c):
    """Add the observation ``steps8`` (i32[8], the n_k) at (r, c) to the knowledge, in place."""
    height, width = cell.shape
    meta[0] = 0
    meta[1] = 0
    n = _set_state(cell, mark, queue, 0, r, c, FREE)
    for k in range(8):
        dr, dc = DROW64[k], DCOL64[k]
        pr, pc = r, c
        for _ in range(steps8[k]):
            if IS_DIAGONAL[k]:
                n = _set_state(cell, mark, queue, n, pr + dr, pc, FREE)
                n = _set_state(cell, mark, queue, n, pr, pc + dc, FREE)
            pr += dr
            pc += dc
            n = _set_state(cell, mark, queue, n, pr, pc, FREE)
        qr, qc = pr + dr, pc + dc
        if not IS_DIAGONAL[k]:
            n = _set_state(cell, mark, queue, n, qr, qc, BLOCKED)
            continue
        sr, sc = min(pr, qr), min(pc, qc)
        if sr >= 0 and sc >= 0 and sr + 1 < height and sc + 1 < width and not clause[sr, sc]:
            clause[sr, sc] = 1
            for a in range(2):
                for b in range(2):
                    n = _push(mark, queue, n, sr + a, sc + b, width)
    if n > queue.shape[0]:  # overflow: refresh the whole map
        _refresh_all(cell, illegal, clause, mark, queue, changed, changed_old, meta)
        return
    i = 0
    while i < n <= queue.shape[0]:  # the clause deduction on every square touching a changed cell
        x = queue[i]
        xr, xc = x // width, x % width
        for a in range(2):
            for b in range(2):
                n = _close_square(cell, clause, mark, queue, n, xr - a, xc - b)
        i += 1
    if n > queue.shape[0]:  # overflow during the deduction: redo it as a whole-map refresh
        _refresh_all(cell, illegal, clause, mark, queue, changed, changed_old, meta)
        return
    # the illegal bits of every cell within Chebyshev distance 2 of a changed cell, each once
    for i in range(n):
        x = queue[i]
        xr, xc = x // width, x % width
        for yr in range(max(0, xr - 2), min(height, xr + 3)):
            for yc in range(max(0, xc - 2), min(width, xc + 3)):
                if mark[yr, yc] & 2 == 0:
                    mark[yr, yc] |= 2
                    _record(illegal, changed, changed_old, meta, yr, yc, illegal_bits(cell, clause, yr, yc), width)
    for i in range(n):
        x = queue[i]
        xr, xc = x // width, x % width
        for yr in range(max(0, xr - 2), min(height, xr + 3)):
            for yc in range(max(0, xc - 2), min(width, xc + 3)):
                mark[yr, yc] = 0


@numba.njit(cache=True, nogil=True)
def reset_knowledge(cell, illegal, clause, mark, queue, changed, changed_old, meta):
    """Forget everything, in place: all cells unknown; only the moves leaving the map are known illegal."""
    height, width = cell.shape
    cell[:] = UNKNOWN
    clause[:] = 0
    mark[:] = 0
    meta[:] = 0
    illegal[:] = 0  # with nothing known only the border cells have moves known illegal
    for r in range(height):
        for c in (0, width - 1):
            illegal[r, c] = illegal_bits(cell, clause, r, c)
    for c in range(width):
        for r in (0, height - 1):
            illegal[r, c] = illegal_bits(cell, clause, r, c)


def ranges_to_steps(ranges) -> np.ndarray:
    """i32[8]: the n_k of ranges f32[8] (``range_k / step_k``, rounded)."""
    ranges = np.asarray(ranges, np.float64).reshape(NUM_MOVES)
    return np.rint(ranges / STEP_COST).astype(np.int32)


def sense(knowledge: Knowledge, ranges, row: int, col: int) -> Knowledge:
    """Add what the ranges f32[8] sensed at (row, col) imply to ``knowledge`` (in place; returned)."""
    height, width = knowledge.cell.shape
    if not (0 <= row < height and 0 <= col < width):
        raise JaxnavError(f"cell ({row}, {col}) is outside the {height}x{width} knowledge map")
    sense_steps(*knowledge, ranges_to_steps(ranges), int(row), int(col))
    return knowledge


__all__ = ["BLOCKED", "FREE", "QUEUE", "UNKNOWN", "Knowledge", "illegal_bits", "new_knowledge", "ranges_to_steps",
           "reset_knowledge",
           "sense", "sense_steps", "square_known_not_free"]
