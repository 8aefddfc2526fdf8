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

import numpy as np

NUM_MOVES = 8
MOVE_NAMES = ("E", "SE", "S", "SW", "W", "NW", "N", "NE")
DROW = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int32)  # i32[8]
DCOL = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int32)  # i32[8]
IS_DIAGONAL = (DROW != 0) & (DCOL != 0)  # bool[8]
SQRT2 = math.sqrt(2.0)
STEP_COST = np.where(IS_DIAGONAL, SQRT2, 1.0)  # f64[8]: octile cost of each move


def move_index(drow: int, dcol: int) -> int:
    """The index of the move with displacement ``(drow, dcol)``; ValueError if there is none."""
    for k in range(NUM_MOVES):
        if DROW[k] == drow and DCOL[k] == dcol:
            return k
    raise ValueError(f"({drow}, {dcol}) is not one of the eight moves")


def is_free(blocked: np.ndarray, row: int, col: int) -> bool:
    """True when ``(row, col)`` lies inside ``blocked`` (bool[H, W]) and is passable."""
    height, width = blocked.shape
    return 0 <= row < height and 0 <= col < width and not blocked[row, col]


def move_legal(blocked: np.ndarray, row: int, col: int, k: int, cut_corners: bool = False) -> bool:
    """Whether move ``k`` from ``(row, col)`` is legal: destination free and, unless
    ``cut_corners``, both side cells of a diagonal move free."""
    dr, dc = int(DROW[k]), int(DCOL[k])
    if not is_free(blocked, row + dr, col + dc):
        return False
    if IS_DIAGONAL[k] and not cut_corners:
        return is_free(blocked, row + dr, col) and is_free(blocked, row, col + dc)
    return True


def octile(drow, dcol, xp=np):
    """Octile distance of displacement arrays; pass ``xp=jax.numpy`` inside traced code."""
    adr, adc = xp.abs(drow), xp.abs(dcol)
    lo = xp.minimum(adr, adc)
    return (adr + adc - 2 * lo) + SQRT2 * lo
