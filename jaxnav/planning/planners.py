"""The memoryless and the light-memory online planners (Numba, one problem per call): greedy, Bug2, LRTA*.

Each kernel sees the map only through the sensed moves at its current cell, ``steps[:, r, c]``
(i32[8, H, W], :func:`jaxnav.sim.sensing.range_steps`; move ``k`` is legal iff ``steps[k, r, c] > 0``, i.e.
range ``k`` > 0), plus the goal's position and its own memory. None of the three needs the knowledge map
(:mod:`jaxnav.planning.knowledge`): greedy has no memory, Bug2 keeps a handful of scalars and LRTA* its h
table. Every move taken is legal without corner cutting, whatever the protocol.

LRTA*'s table is a dense f32[H, W] per problem, -1 meaning "not learned yet, use the octile distance" (lazy
initialisation: one fill, no hashing): 4 bytes a cell, 1 MB on 512x512. A trial updates at most ``budget``
cells, so a hash table would hold far fewer entries (a 2x-budget DAO trial: hundreds), but every lookup of
the eight neighbours would hash; the dense table is the faster choice while problems run a few per core.

Common kernel signature (see :mod:`jaxnav.planning.online`):
``kernel(steps, sr, sc, gr, gc, budget, goal_r2, trials, cells i32[T+1, 2], trial_lengths f64[trials])
-> (status, steps_taken, length)``; ``status`` is :data:`SUCCESS`, :data:`TIMEOUT` (``budget`` moves made
without reaching the goal) or :data:`GAVE_UP` (the planner knows it cannot get there); ``cells`` receives
the start then the cell after each move (rows past the last move are left untouched); success is a squared
euclidean distance to the goal of at most ``goal_r2``, checked at the start and after every move.
"""

from __future__ import annotations

import numba
import numpy as np

from jaxnav.moves import DCOL64, DROW64, STEP_COST, octile

SUCCESS, TIMEOUT, GAVE_UP = 1, 2, 3



@numba.njit(cache=True, nogil=True)
def at_goal(r, c, gr, gc, goal_r2):
    """Whether (r, c) is within squared distance ``goal_r2`` of (gr, gc)."""
    return (r - gr) * (r - gr) + (c - gc) * (c - gc) <= goal_r2


@numba.njit(cache=True, nogil=True)
def advance(r, c, k, n, length, cells):
    """Take move ``k`` from (r, c): the new cell, step count and length, the cell recorded in ``cells[n]``."""
    r, c = r + DROW64[k], c + DCOL64[k]
    n += 1
    length += STEP_COST[k]
    cells[n, 0], cells[n, 1] = r, c
    return r, c, n, length


@numba.njit(cache=True, nogil=True)
def greedy_kernel(steps, sr, sc, gr, gc, budget, goal_r2, trials, cells, trial_lengths):
    """Greedy: the legal move whose destination is nearest the goal (euclidean; lowest index on ties)."""
    r, c, n, length = sr, sc, 0, 0.0
    cells[0, 0], cells[0, 1] = r, c
    status = TIMEOUT
    if at_goal(r, c, gr, gc, goal_r2):
        status = SUCCESS
    while status == TIMEOUT and n < budget:
        best, best_d = -1, np.int64(1) << 62
        for k in range(8):
            if steps[k, r, c] > 0:
                nr, nc = r + DROW64[k], c + DCOL64[k]
                d = (nr - gr) * (nr - gr) + (nc - gc) * (nc - gc)
                if d < best_d:
                    best, best_d = k, d
        if best < 0:
            status = GAVE_UP
            break
        r, c, n, length = advance(r, c, best, n, length, cells)
        if at_goal(r, c, gr, gc, goal_r2):
            status = SUCCESS
    trial_lengths[:] = np.nan
    trial_lengths[0] = length if status == SUCCESS else np.nan
    return status, n, length


@numba.njit(cache=True, nogil=True)
def on_mline(r, c, sr, sc, gr, gc):
    """Whether (r, c) is a cell of the M-line: the 4-connected band of cells whose unit square the segment
    start-goal crosses (``2 |cross| <= |drow| + |dcol|``, inside the segment's bounding box)."""
    if r < min(sr, gr) or r > max(sr, gr) or c < min(sc, gc) or c > max(sc, gc):
        return False
    drow, dcol = gr - sr, gc - sc
    cross = (r - sr) * dcol - (c - sc) * drow
    return 2 * abs(cross) <= abs(drow) + abs(dcol)


@numba.njit(cache=True, nogil=True)
def _mline_move(steps, r, c, sr, sc, gr, gc, legal_only):
    """The move to the M-line cell nearest the goal among the neighbours closer to it than (r, c); -1 if none."""
    here = (r - gr) * (r - gr) + (c - gc) * (c - gc)
    best, best_d = -1, here
    for k in range(8):
        if legal_only and steps[k, r, c] <= 0:
            continue
        nr, nc = r + DROW64[k], c + DCOL64[k]
        d = (nr - gr) * (nr - gr) + (nc - gc) * (nc - gc)
        if d < best_d and on_mline(nr, nc, sr, sc, gr, gc):
            best, best_d = k, d
    return best


@numba.njit(cache=True, nogil=True)
def bug2_kernel(steps, sr, sc, gr, gc, budget, goal_r2, trials, cells, trial_lengths):
    """Grid Bug2 (Lumelsky & Stepanov 1987): along the M-line to the goal; when blocked, follow the wall with
    the right hand (scan from 90 degrees right of the heading, turning left) until the M-line is met again
    nearer the goal than the hit point with a legal M-line move onwards; back at the hit point leaving by
    the same move = a full loop around the obstacle: the goal is unreachable (GAVE_UP)."""
    r, c, n, length = sr, sc, 0, 0.0
    cells[0, 0], cells[0, 1] = r, c
    following = False
    hit_r, hit_c, hit_d, first_move, heading, since_hit = -1, -1, 0, -1, 0, 0
    status = TIMEOUT
    if at_goal(r, c, gr, gc, goal_r2):
        status = SUCCESS
    while status == TIMEOUT and n < budget:
        k = -1
        if not following:
            k = _mline_move(steps, r, c, sr, sc, gr, gc, True)
            if k < 0:  # a hit point: turn left until a move is legal, the wall on the right
                want = _mline_move(steps, r, c, sr, sc, gr, gc, False)
                want = max(want, 0)
                following = True
                hit_r, hit_c = r, c
                hit_d = (r - gr) * (r - gr) + (c - gc) * (c - gc)
                heading = (want + 6) % 8
                first_move, since_hit = -1, 0
        if following:
            for j in range(8):
                kk = (heading + 2 - j) % 8
                if steps[kk, r, c] > 0:
                    k = kk
                    break
            if k < 0:
                status = GAVE_UP
                break
            if r == hit_r and c == hit_c:
                if first_move < 0:
                    first_move = k
                elif k == first_move and since_hit > 0:
                    status = GAVE_UP
                    break
            heading = k
            since_hit += 1
        r, c, n, length = advance(r, c, k, n, length, cells)
        if at_goal(r, c, gr, gc, goal_r2):
            status = SUCCESS
        elif following and on_mline(r, c, sr, sc, gr, gc):
            d = (r - gr) * (r - gr) + (c - gc) * (c - gc)
            if d < hit_d and _mline_move(steps, r, c, sr, sc, gr, gc, True) >= 0:
                following = False
    trial_lengths[:] = np.nan
    trial_lengths[0] = length if status == SUCCESS else np.nan
    return status, n, length


@numba.njit(cache=True, nogil=True)
def lrta_trial(steps, h, sr, sc, gr, gc, budget, goal_r2, cells, record):
    """One LRTA* trial (Korf 1990, lookahead one) updating ``h`` (f32[H, W], < 0 = not yet learned: the octile
    distance) in place; returns (status, steps, length)."""
    r, c, n, length = sr, sc, 0, 0.0
    if record:
        cells[0, 0], cells[0, 1] = r, c
    if at_goal(r, c, gr, gc, goal_r2):
        return SUCCESS, 0, 0.0
    while n < budget:
        best, best_f = -1, np.inf
        for k in range(8):
            if steps[k, r, c] > 0:
                nr, nc = r + DROW64[k], c + DCOL64[k]
                hv = h[nr, nc]
                f = STEP_COST[k] + (octile(nr, nc, gr, gc) if hv < 0 else hv)
                if f < best_f:
                    best, best_f = k, f
        if best < 0:
            return GAVE_UP, n, length
        here = h[r, c]
        if here < 0:
            here = octile(r, c, gr, gc)
        h[r, c] = max(here, best_f)
        r, c = r + DROW64[best], c + DCOL64[best]
        n += 1
        length += STEP_COST[best]
        if record:
            cells[n, 0], cells[n, 1] = r, c
        if at_goal(r, c, gr, gc, goal_r2):
            return SUCCESS, n, length
    return TIMEOUT, n, length


@numba.njit(cache=True, nogil=True)
def lrta_kernel(steps, sr, sc, gr, gc, budget, goal_r2, trials, cells, trial_lengths):
    """LRTA*: ``trials`` trials from the start keeping the learned h; the outcome and cells are the first
    trial's, ``trial_lengths[j]`` the length of trial j (NaN if it failed)."""
    height, width = steps.shape[1], steps.shape[2]
    h = np.full((height, width), np.float32(-1.0))
    first_status, first_n, first_len = TIMEOUT, 0, 0.0
    for t in range(trials):
        status, n, length = lrta_trial(steps, h, sr, sc, gr, gc, budget, goal_r2, cells, t == 0)
        trial_lengths[t] = length if status == SUCCESS else np.nan
        if t == 0:
            first_status, first_n, first_len = status, n, length
    return first_status, first_n, first_len


def lrta_table(steps: np.ndarray, start, goal, budget: int, goal_r2: int = 0, trials: int = 1):
    """(h f32[H, W] as learned after ``trials`` trials, -1 = never updated; lengths f64[trials], NaN = failed)."""
    h = np.full(steps.shape[1:], -1.0, np.float32)
    cells = np.zeros((budget + 1, 2), np.int32)
    lengths = np.full(trials, np.nan)
    for t in range(trials):
        status, _, length = lrta_trial(steps, h, int(start[0]), int(start[1]), int(goal[0]), int(goal[1]),
                                       int(budget), int(goal_r2), cells, False)
        lengths[t] = length if status == SUCCESS else np.nan
    return h, lengths


__all__ = ["GAVE_UP", "SUCCESS", "TIMEOUT", "at_goal", "bug2_kernel", "greedy_kernel", "lrta_kernel", "lrta_table",
           "lrta_trial", "octile", "on_mline"]
