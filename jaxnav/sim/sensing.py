"""The eight proximity ranges and the 11-input observation: one definition for the
dataset pipeline and the simulator alike.

Range ``k`` at a cell is the euclidean distance the agent can travel along move
``k`` (see :mod:`jaxnav.moves`) before it would enter a blocked cell, leave the
map or, on a diagonal, cut a corner: ``n_k * step_k`` where ``n_k`` is the number
of consecutive *legal* moves ``k`` and ``step_k`` is 1 or sqrt(2). So range 0
means move ``k`` is illegal here. The directions are fixed and the maps static,
so the ranges of every cell are computed once per map on the host
(:func:`range_maps`); inside JAX a range is a gather.

The observation (f32[11]) is ``[range_0 .. range_7, angle, distance, prev_action]``
with ``angle = atan2(yG - yA, xG - xA)`` in the file frame (y = row, downwards;
the same frame as the move angles ``k * 45`` degrees), the euclidean distance in
cells and the previous move index (0..7) as a float. Raw units are kept here;
scaling for a network lives with the model.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxnav import moves
from jaxnav.moves import DCOL, DROW, NUM_MOVES, STEP_COST, move_of_delta

OBS_SIZE = 11
RANGE_SLICE = slice(0, 8)
ANGLE, DISTANCE, PREV_ACTION = 8, 9, 10


def legal_moves_map(blocked: np.ndarray) -> np.ndarray:
    """bool[8, H, W]: whether each move is legal from each free cell (no corner cutting; none from a blocked cell).

    ``blocked``: bool[H, W]. Cells outside the map count as blocked. The rule: :func:`jaxnav.moves.move_legal`.
    """
    return moves.legal_moves_map(blocked) & ~np.asarray(blocked, bool)[None]


def range_steps(blocked: np.ndarray) -> np.ndarray:
    """i32[8, H, W]: the number of consecutive legal moves ``k`` from each cell.

    ``steps[k, r, c] = legal[k, r, c] * (1 + steps[k, r + dr, c + dc])``, evaluated as
    a sweep from the far side of the map, one whole row (or column) at a time.
    """
    legal = legal_moves_map(blocked)
    height, width = blocked.shape
    steps = np.zeros((NUM_MOVES, height, width), dtype=np.int32)
    for k in range(NUM_MOVES):
        dr, dc = int(DROW[k]), int(DCOL[k])
        out, lk = steps[k], legal[k]
        if dr == 0:  # E or W: sweep columns
            cols = range(width - 1, -1, -1) if dc > 0 else range(width)
            for c in cols:
                nc = c + dc
                if 0 <= nc < width:
                    out[:, c] = lk[:, c] * (1 + out[:, nc])
                else:
                    out[:, c] = 0
            continue
        rows = range(height - 1, -1, -1) if dr > 0 else range(height)
        for r in rows:
            nr = r + dr
            if not 0 <= nr < height:
                out[r] = 0
                continue
            nxt = np.zeros(width, dtype=np.int32)
            if dc == 0:
                nxt[:] = out[nr]
            elif dc > 0:
                nxt[:-1] = out[nr, 1:]
            else:
                nxt[1:] = out[nr, :-1]
            out[r] = lk[r] * (1 + nxt)
    return steps


def range_maps(blocked: np.ndarray) -> np.ndarray:
    """f32[8, H, W]: the eight proximity ranges (euclidean, uncapped) of every cell."""
    return (range_steps(blocked) * STEP_COST[:, None, None]).astype(np.float32)


def observe(ranges, pos, goal, prev_action, range_cap: float | None = None):
    """The 11-input observation of one agent (pure JAX; vmap it over agents).

    ``ranges``: f32[8] at the agent's cell; ``pos``, ``goal``: i32[2] (row, col);
    ``prev_action``: i32[]; ``range_cap``: optional static cap on each range.
    Returns f32[11].
    """
    ranges = jnp.asarray(ranges, jnp.float32)
    if range_cap is not None:
        ranges = jnp.minimum(ranges, jnp.float32(range_cap))
    delta = (jnp.asarray(goal) - jnp.asarray(pos)).astype(jnp.float32)  # (drow, dcol) = (dy, dx)
    angle = jnp.arctan2(delta[0], delta[1])
    distance = jnp.sqrt(delta[0] ** 2 + delta[1] ** 2)
    prev = jnp.asarray(prev_action, jnp.float32)
    return jnp.concatenate([ranges, jnp.stack([angle, distance, prev])])


def initial_prev_action(pos, goal, xp=np):
    """i32[...]: the previous-action input at the first step of a path: the move nearest the goal direction.

    ``pos``, ``goal``: i32[..., 2] (row, col). The one convention for the dataset and the
    simulator. Exact integer arithmetic (no atan2): the displacement is "near horizontal"
    when ``|drow| < (sqrt2 - 1) |dcol|``, i.e. ``(|drow| + |dcol|)**2 < 2 dcol**2`` (never
    a tie for integers), likewise near vertical; otherwise diagonal. ``pos == goal`` gives 0.
    Pass ``xp=jax.numpy`` inside traced code.
    """
    delta = xp.asarray(goal, dtype=xp.int32) - xp.asarray(pos, dtype=xp.int32)
    drow, dcol = delta[..., 0], delta[..., 1]
    total = (xp.abs(drow) + xp.abs(dcol)) ** 2
    srow = xp.where(total < 2 * dcol * dcol, 0, xp.sign(drow))
    scol = xp.where(total < 2 * drow * drow, 0, xp.sign(dcol))
    return xp.maximum(move_of_delta(srow, scol, xp), 0)  # (0, 0): 0 (E)
