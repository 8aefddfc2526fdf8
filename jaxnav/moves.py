"""The eight moves, in the one fixed order used everywhere in jaxnav.

Move ``k`` points at angle ``k * 45`` degrees in the frame of the Moving AI files
(x = column to the right, y = row downwards), so the relative-angle input
``atan2(yG - yA, xG - xA)`` and the move indices share one frame:

====  ====  =====  =====
k     name  drow   dcol
====  ====  =====  =====
0     E      0     +1
1     SE    +1     +1
2     S     +1      0
3     SW    +1     -1
4     W      0     -1
5     NW    -1     -1
6     N     -1      0
7     NE    -1     +1
====  ====  =====  =====

A diagonal move may not cut a corner: both cells beside it must be passable
(the Moving AI benchmark rule), unless a protocol explicitly allows it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from jaxnav.errors import InputError

NUM_MOVES = 8
MOVE_NAMES = ("E", "SE", "S", "SW", "W", "NW", "N", "NE")
DROW = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int32)  # i32[8]
DCOL = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int32)  # i32[8]
IS_DIAGONAL = (DROW != 0) & (DCOL != 0)  # bool[8]
SQRT2 = math.sqrt(2.0)
STEP_COST = np.where(IS_DIAGONAL, SQRT2, 1.0)  # f64[8]: octile cost of each move
DROW64, DCOL64 = DROW.astype(np.int64), DCOL.astype(np.int64)  # i64[8]: the Numba kernels' (frozen in as constants)
MOVE_OF_DELTA = np.full((3, 3), -1, np.int32)  # i32[3, 3]: [drow + 1, dcol + 1] -> the move; -1 at (0, 0)
MOVE_OF_DELTA[DROW + 1, DCOL + 1] = np.arange(NUM_MOVES)


def move_of_delta(drow, dcol, xp=np):
    """i32[...]: the move of each displacement ``(drow, dcol)`` (int arrays of one shape), -1 where it is
    not one of the eight moves (``(0, 0)`` or a component outside -1..1). Pass ``xp=jax.numpy`` in traced code."""
    drow, dcol = xp.asarray(drow), xp.asarray(dcol)
    king = (xp.abs(drow) <= 1) & (xp.abs(dcol) <= 1)
    move = xp.asarray(MOVE_OF_DELTA)[xp.clip(drow + 1, 0, 2), xp.clip(dcol + 1, 0, 2)]
    return xp.where(king, move, -1).astype(xp.int32)


def move_index(drow: int, dcol: int) -> int:
    """The index of the move with displacement ``(drow, dcol)``; InputError if there is none."""
    k = int(move_of_delta(int(drow), int(dcol)))
    if k < 0:
        raise InputError(f"({drow}, {dcol}) is not one of the eight moves")
    return k


@numba.njit(cache=True, nogil=True)
def octile(r, c, gr, gc):
    """f64[]: the octile distance between cells ``(r, c)`` and ``(gr, gc)`` (Numba: from Python or njit)."""
    adr, adc = abs(r - gr), abs(c - gc)
    lo = min(adr, adc)
    return float(adr + adc - 2 * lo) + SQRT2 * lo


@numba.njit(cache=True, nogil=True, inline="always")
def is_free(blocked, row, col):
    """True when ``(row, col)`` lies inside ``blocked`` (bool[H, W]) and is passable (Numba: from Python or njit)."""
    height, width = blocked.shape
    return 0 <= row < height and 0 <= col < width and not blocked[row, col]


@numba.njit(cache=True, nogil=True, inline="always")  # inlined into the kernels that call it
def move_legal(blocked, row, col, k, cut_corners=False):
    """THE legal-move rule: move ``k`` from ``(row, col)`` is legal when its destination is free and, unless
    ``cut_corners``, both side cells of a diagonal move are free (the origin is not checked).

    Numba-compiled: call it from Python or from other njit kernels; :func:`legal_moves_map` is its
    vectorised form.
    """
    dr, dc = DROW64[k], DCOL64[k]
    if not is_free(blocked, row + dr, col + dc):
        return False
    if IS_DIAGONAL[k] and not cut_corners:
        return is_free(blocked, row + dr, col) and is_free(blocked, row, col + dc)
    return True


def legal_moves_map(blocked: np.ndarray, cut_corners: bool = False) -> np.ndarray:
    """bool[8, H, W]: :func:`move_legal` of every move from every cell of ``blocked`` (bool[H, W]), vectorised."""
    blocked = np.asarray(blocked, dtype=bool)
    height, width = blocked.shape
    free = np.zeros((height + 2, width + 2), dtype=bool)
    free[1:-1, 1:-1] = ~blocked

    def shifted(dr: int, dc: int) -> np.ndarray:  # free[r + dr, c + dc] for every (r, c)
        return free[1 + dr : 1 + dr + height, 1 + dc : 1 + dc + width]

    legal = np.empty((NUM_MOVES, height, width), dtype=bool)
    for k in range(NUM_MOVES):
        dr, dc = int(DROW[k]), int(DCOL[k])
        legal[k] = shifted(dr, dc)
        if IS_DIAGONAL[k] and not cut_corners:
            legal[k] &= shifted(dr, 0) & shifted(0, dc)
    return legal


def move_bits(legal: np.ndarray) -> np.ndarray:
    """u8[H, W]: bit ``k`` set where ``legal[k]`` (bool[8, H, W]) is."""
    bits = np.zeros(legal.shape[1:], dtype=np.uint8)
    for k in range(NUM_MOVES):
        bits |= legal[k].astype(np.uint8) << np.uint8(k)
    return bits
