"""The knowledge window: what the eight ranges proved about the cells around the agent, in its JAX carry.

The agent's cell relative to its goal, ``p = pos - goal``, is recovered from the observation alone
(:func:`jaxnav.agents.memory.offset_from_obs`; exact for offsets up to 1,000). The window is the ``M x M``
block of goal-relative cells ``q`` with ``q - p`` in ``[-M/2, M/2 - 1]^2`` (the agent at offset ``(0, 0)``,
``M`` a power of two, :class:`WindowConfig`). It is stored as a ring (toroidal) buffer: cell ``q`` lives in
slot ``q mod M``, so a move never copies the window; the goal is slot ``(0, 0)``.

What a slot holds is exactly the knowledge of :mod:`jaxnav.planning.knowledge`, restricted to the window:

- *facts* are what an observation proves about cells and 2x2 squares lying inside the window when it is
  made: the own cell and the ray cells (and the two side cells of every diagonal step) FREE, the stop cell
  of an orthogonal ray BLOCKED, the stopped square of a diagonal ray a *clause* ("not all four free"; kept
  only when the whole square is inside the window), and the clause deduction (the only non-free cell of a
  clause square is BLOCKED, once derived a fact of that cell);
- a fact is kept while its cell (or every cell of its square) stays inside the window; a cell that leaves
  the window is *forgotten* (its slot is reset when the window moves; a clause is dropped when any cell of
  its square leaves) -- the window's "overflow". Facts about cells outside the window are never recorded;
- the known-illegal moves are :mod:`jaxnav.planning.knowledge`'s rule on these facts, every cell outside
  the window counting as UNKNOWN with no clause. Moves that leave the window are not edges of the
  window's graph (:func:`edge_masks`; :func:`window_illegal` sets their bit too).

With no forgetting (a map smaller than ``M/2 - 1`` cells a side, padded with blocked cells) the window is the
knowledge map of :mod:`jaxnav.planning.knowledge` cropped to the window (tested); with forgetting it equals
the slow twin :class:`jaxnav.testing.window.NumpyWindow` (tested). Everything is dense ``M x M`` array work
(wrapped slices and compares, no scatter), one agent per call: vmap it.

The code is shaped for XLA's CPU backend, where a vmapped batch makes every materialised intermediate a pass
over ``B M^2`` values and XLA fuses cheap producers into every consumer, recomputing them per slot: a toroidal
read copies whole wrap rows once and reads the rows flat (:func:`wrap_reader`); flags read at several offsets
are packed as bits of one byte per slot, so one padded copy serves them all; the observation's facts are
separable into one byte of ray bits per row and per column (:func:`observation_facts`); the eight edge masks
travel as one byte per slot (:func:`edge_bits`); ``x mod M`` is ``x & (M - 1)`` (:func:`slot_offsets`). Each is
exact: the outputs are those of the plain formulation bit for bit.

The ranges must be uncapped within the window (a protocol's ``range_cap``, if any, must exceed
``M/2 * sqrt 2``): a capped ray proves no stop.

Memory per agent: ``cell`` and ``clause`` u8[M, M], the distance field f32[M, M] (:mod:`jaxnav.agents.field`)
and the centre i32[2]: ``6 M^2 + 8`` bytes (6,152 B at M = 32, 24,584 B at M = 64); with a coarse level
(``WindowConfig.coarse``, :mod:`jaxnav.agents.coarse`: blocks far past the window, what the window learnt about them
kept after it forgets their cells) its ``9 C^2 + 8`` bytes more.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.agents.coarse import CoarseConfig, CoarseState, empty_coarse
from jaxnav.agents.memory import offset_from_obs, ray_steps
from jaxnav.agents.ring import inside_window, slot_offsets, wrap_reader
from jaxnav.errors import ConfigError
from jaxnav.moves import DCOL, DROW, IS_DIAGONAL, NUM_MOVES

UNKNOWN, FREE, BLOCKED = 0, 1, 2  # the cell states of jaxnav.planning.knowledge
BORDERS = ("all", "nearest")
MIN_SIZE, MAX_SIZE = 16, 512
# The features of an unknown cell that the field's learned cost map weighs (jaxnav.agents.field.cost_map), in the
# order of WindowConfig.unknown_cost: a bias, then the cell's known-blocked and known-free neighbours inside the
# window, counted apart on its four sides and its four corners (a 3 x 3 kernel with the grid's eight symmetries).
COST_FEATURES = ("bias", "blocked-sides", "blocked-corners", "free-sides", "free-corners")


@dataclasses.dataclass(frozen=True)
class WindowConfig:
    """Static settings of the window and its field (hashable)."""

    size: int = 64  # M: the window is M x M cells around the agent (a power of two, 16 .. 512)
    sweeps: int = 2  # K: relaxation sweeps of the distance field per step (>= 1)
    border: str = "all"  # goal outside the window: "all" border cells or the "nearest" one start at their octile
    # the learned cost map on unknown cells (jaxnav.agents.field.cost_map): one weight per COST_FEATURES entry;
    # empty: every cell costs its step (the free-space assumption). Fitted by `algo: field-fit` (jaxnav.training.fit)
    unknown_cost: tuple[float, ...] = ()
    # the coarse level of the memory (jaxnav.agents.coarse): blocks far past the window, whose field is the border
    # condition of this one; size 0 (default): none, the border starts at the free-space octile
    coarse: CoarseConfig = CoarseConfig()

    def validate(self) -> WindowConfig:
        """Raise a one-line ConfigError naming the first bad key; return self."""
        m = self.size
        if isinstance(m, bool) or not isinstance(m, int) or not MIN_SIZE <= m <= MAX_SIZE or m & (m - 1):
            raise ConfigError(f"window.size must be a power of two in [{MIN_SIZE}, {MAX_SIZE}], got {m!r}")
        if isinstance(self.sweeps, bool) or not isinstance(self.sweeps, int) or self.sweeps < 1:
            raise ConfigError(f"window.sweeps must be an integer >= 1, got {self.sweeps!r}")
        if self.border not in BORDERS:
            raise ConfigError(f"window.border must be one of {', '.join(BORDERS)}, got {self.border!r}")
        cost = self.unknown_cost
        if not isinstance(cost, tuple) or len(cost) not in (0, len(COST_FEATURES)) or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) for x in cost):
            raise ConfigError(f"window.unknown_cost must be empty or {len(COST_FEATURES)} finite numbers (weights of "
                              f"{', '.join(COST_FEATURES)}), got {cost!r}")
        if not isinstance(self.coarse, CoarseConfig):
            raise ConfigError(f"window.coarse must be a mapping of coarse settings, got {self.coarse!r}")
        self.coarse.validate(m)
        if self.coarse.on and self.border != "all":
            raise ConfigError(f"window.border must be all with a coarse level (window.coarse.size = "
                              f"{self.coarse.size}), got {self.border!r}")
        return self

    def bytes_per_agent(self) -> int:
        """Bytes of one agent's :class:`WindowState` (the coarse level's included)."""
        return 6 * self.size * self.size + 8 + self.coarse.bytes_per_agent()


class WindowState(NamedTuple):
    """One agent's window (see the module docstring); batched agents add a leading axis."""

    cell: jax.Array  # u8[M, M]: UNKNOWN / FREE / BLOCKED of the cell in each slot
    clause: jax.Array  # u8[M, M]: 1 = the square with this slot's cell as top-left is known not all free (a stop)
    field: jax.Array  # f32[M, M]: the distance-to-goal field (jaxnav.agents.field); inf = no path known
    centre: jax.Array  # i32[2]: the agent's goal-relative cell at the last update (the window's centre)
    coarse: CoarseState | None = None  # the coarse level (jaxnav.agents.coarse) when the config has one


def empty_window(cfg: WindowConfig) -> WindowState:
    """The window at a path start: everything unknown, no distance known."""
    m = cfg.size
    zeros = jnp.zeros((m, m), jnp.uint8)
    coarse = empty_coarse(cfg.coarse) if cfg.coarse.on else None
    return WindowState(zeros, zeros, jnp.full((m, m), jnp.inf, jnp.float32), jnp.zeros(2, jnp.int32), coarse)


# ---------------------------------------------------------------------------- the knowledge rule (the ring's geometry:
# jaxnav.agents.ring, shared with the coarse level)


def square_known_not_free(cell_at, clause_at, a: int, b: int):
    """bool[...]: the square with top-left ``u + (a, b)`` is known not all free (knowledge.py's rule).

    ``cell_at(a, b)`` / ``clause_at(a, b)`` read the cell state / clause flag at ``u + (a, b)`` for every
    ``u``. The reads are correct for squares inside the window: a read that crosses the window's edge is
    always masked by a clause flag, and the window stores no clause of a square reaching outside it."""
    blocked = _any([cell_at(a + i, b + j) == BLOCKED for i in (0, 1) for j in (0, 1)])
    up = (clause_at(a - 1, b) != 0) & (cell_at(a - 1, b) == FREE) & (cell_at(a - 1, b + 1) == FREE)
    down = (clause_at(a + 1, b) != 0) & (cell_at(a + 2, b) == FREE) & (cell_at(a + 2, b + 1) == FREE)
    left = (clause_at(a, b - 1) != 0) & (cell_at(a, b - 1) == FREE) & (cell_at(a + 1, b - 1) == FREE)
    right = (clause_at(a, b + 1) != 0) & (cell_at(a, b + 2) == FREE) & (cell_at(a + 1, b + 2) == FREE)
    return blocked | (clause_at(a, b) != 0) | up | down | left | right


def _any(parts):
    """The elementwise OR of a list of bool arrays."""
    out = parts[0]
    for p in parts[1:]:
        out = out | p
    return out


def move_open(cell_at, clause_at) -> list:
    """8 bool[...]: move ``k`` from ``u`` is not known illegal (knowledge.py's rule; no window bounds)."""
    own_free = cell_at(0, 0) != BLOCKED
    out = []
    for k in range(NUM_MOVES):
        dr, dc = int(DROW[k]), int(DCOL[k])
        if IS_DIAGONAL[k]:
            out.append(~square_known_not_free(cell_at, clause_at, min(0, dr), min(0, dc)))
        else:
            out.append(own_free & (cell_at(dr, dc) != BLOCKED))
    return out


def _packed_reader(flags: dict, reach: int) -> dict:
    """``{name: read}``: each bool[M, M] flag as :func:`wrap_reader` reads it, all packed as bits of one byte per
    slot so that one padded array serves every flag (a copy per flag otherwise)."""
    packed = jnp.zeros(next(iter(flags.values())).shape, jnp.uint8)
    for i, flag in enumerate(flags.values()):
        packed = packed | jnp.where(flag, jnp.uint8(1 << i), jnp.uint8(0))
    read = wrap_reader(packed, reach)

    def reader(i: int):
        return lambda a, b: (read(a, b) & jnp.uint8(1 << i)) != 0
    return {name: reader(i) for i, name in enumerate(flags)}


def squares_known_not_free(cell, clause):
    """bool[M, M]: the square with each slot's cell as top-left is known not all free (exact for the squares inside
    the window, the only ones the graph's edges use)."""
    read = _packed_reader({"free": cell == FREE, "blocked": cell == BLOCKED, "clause": clause != 0}, 2)

    def cell_at(a: int, b: int):  # FREE, BLOCKED or UNKNOWN (standing for any other state)
        return jnp.where(read["free"](a, b), jnp.uint8(FREE),
                         jnp.where(read["blocked"](a, b), jnp.uint8(BLOCKED), jnp.uint8(UNKNOWN)))
    return square_known_not_free(cell_at, read["clause"], 0, 0)


def edge_list(state: WindowState) -> list:
    """8 bool[M, M]: move ``k`` from the cell in each slot is an edge of the window's graph (both ends inside the
    window, not known illegal). A list, not a stack: each mask is computed on its own (a stacked ``[8, M, M]``
    array is laid out move-minor by XLA and copied)."""
    m = state.cell.shape[0]
    orow, ocol = slot_offsets(m, state.centre)
    read = _packed_reader({"square": squares_known_not_free(state.cell, state.clause),
                           "free": state.cell != BLOCKED}, 1)
    square, free = read["square"], read["free"]
    edges = []
    for k in range(NUM_MOVES):
        dr, dc = int(DROW[k]), int(DCOL[k])
        if IS_DIAGONAL[k]:
            open_k = ~square(min(0, dr), min(0, dc))
        else:
            open_k = free(0, 0) & free(dr, dc)
        edges.append(open_k & inside_window(orow, ocol, dr, dc, m // 2))
    return edges


def edge_bits(state: WindowState):
    """u8[M, M]: :func:`edge_list` packed, bit ``k`` set where move ``k`` is an edge."""
    bits = jnp.zeros(state.cell.shape, jnp.uint8)
    for k, edge in enumerate(edge_list(state)):
        bits = bits | jnp.where(edge, jnp.uint8(1 << k), jnp.uint8(0))
    return bits


def edge_masks(state: WindowState):
    """bool[8, M, M]: :func:`edge_list` stacked."""
    return jnp.stack(edge_list(state))


def window_illegal(state: WindowState):
    """u8[M, M]: bit ``k`` set where move ``k`` from the slot's cell is known illegal or leaves the window."""
    return ~edge_bits(state)


# ---------------------------------------------------------------------------- one update


def shift(state: WindowState, centre) -> WindowState:
    """The window recentred on ``centre`` (i32[2]): every slot whose cell changed is forgotten (UNKNOWN, no clause,
    field inf); a clause is kept only while its whole square is inside."""
    m = state.cell.shape[0]
    half = m // 2
    new_r, new_c = slot_offsets(m, centre)
    old_r, old_c = slot_offsets(m, state.centre)
    keep_r = new_r + centre[0] == old_r + state.centre[0]  # the slot row describes the same cell row
    keep_c = new_c + centre[1] == old_c + state.centre[1]
    keep = keep_r[:, None] & keep_c[None, :]
    square = keep & (new_r < half - 1)[:, None] & (new_c < half - 1)[None, :]
    return state._replace(cell=jnp.where(keep, state.cell, jnp.uint8(UNKNOWN)),
                          clause=jnp.where(square, state.clause, jnp.uint8(0)),
                          field=jnp.where(keep, state.field, jnp.float32(jnp.inf)),
                          centre=jnp.asarray(centre, jnp.int32))


def observation_facts(size: int, centre, steps):
    """``(cell u8[M, M], clause u8[M, M])``: what ``steps`` (i32[8], the legal moves along each ray) sensed at the
    window's centre prove about the window's cells (ring layout; before the clause deduction).

    Every condition is separable: with ``(r, c)`` a slot's offset from the centre and ``(a, b) = (r dr, c dc)``,
    ray ``k``'s cells are ``a, b`` in ranges of their own (orthogonal: ``a = 0`` and ``1 <= b <= n``, or the
    transpose; diagonal: ``0 <= a, b <= n``) and, for a diagonal, ``|a - b| <= 1`` (``|r - c| <= 1`` for SE / NW,
    ``|r + c| <= 1`` for SW / NE; ``max(a, b) >= 1`` only excludes the own cell, FREE anyway); a stop cell or a
    clause square's top-left is one row times one column. So each ray's row and column conditions are computed
    on the ``M`` offsets alone, as bit ``k`` of one byte per row / column, and a slot ANDs its row's and column's
    bytes (a handful of byte operations per slot instead of eight rays' integer arithmetic)."""
    half = size // 2
    orow, ocol = slot_offsets(size, centre)
    false = jnp.zeros(size, bool)
    conds = {name: [false] * NUM_MOVES for name in ("row_free", "col_free", "row_stop", "col_stop", "row_clause",
                                                  "col_clause")}
    for k in range(NUM_MOVES):
        dr, dc, n = int(DROW[k]), int(DCOL[k]), steps[k]
        a, b = orow * dr, ocol * dc
        if IS_DIAGONAL[k]:  # the ray cells and the side cells: |a - b| <= 1, min(a, b) >= 0, 1 <= max(a, b) <= n
            conds["row_free"][k] = (a >= 0) & (a <= n)
            conds["col_free"][k] = (b >= 0) & (b <= n)
            top, left = jnp.minimum(n * dr, (n + 1) * dr), jnp.minimum(n * dc, (n + 1) * dc)
            whole = (top < half - 1) & (left < half - 1) & (top >= -half) & (left >= -half)
            conds["row_clause"][k] = orow == top
            conds["col_clause"][k] = (ocol == left) & whole
        else:  # the line a = 0 (dr = 0) or b = 0 (dc = 0); t = the other one: free 1 <= t <= n, stop t = n + 1
            conds["row_free"][k] = orow == 0 if dr == 0 else (a >= 1) & (a <= n)
            conds["col_free"][k] = ocol == 0 if dc == 0 else (b >= 1) & (b <= n)
            conds["row_stop"][k] = orow == 0 if dr == 0 else a == n + 1
            conds["col_stop"][k] = ocol == 0 if dc == 0 else b == n + 1
    # bit k of each byte = ray k's condition; summed (distinct bits: an OR) by a reduction, which XLA materialises
    # (M bytes) instead of fusing the per-row arithmetic into every slot
    weights = jnp.asarray([1 << k for k in range(NUM_MOVES)], jnp.uint8)[None, :, None]
    packed = jnp.sum(jnp.stack([jnp.stack(v) for v in conds.values()]).astype(jnp.uint8) * weights, axis=1,
                     dtype=jnp.uint8)
    row_free, col_free, row_stop, col_stop, row_clause, col_clause = packed
    main = sum(1 << k for k in range(NUM_MOVES) if IS_DIAGONAL[k] and DROW[k] == DCOL[k])  # SE, NW: |r - c| <= 1
    anti = sum(1 << k for k in range(NUM_MOVES) if IS_DIAGONAL[k] and DROW[k] != DCOL[k])  # SW, NE: |r + c| <= 1
    orth = sum(1 << k for k in range(NUM_MOVES) if not IS_DIAGONAL[k])
    r, c = orow[:, None], ocol[None, :]
    both = row_free[:, None] & col_free[None, :]
    free = (((both & jnp.uint8(orth)) != 0) | ((r == 0) & (c == 0))
            | (((both & jnp.uint8(main)) != 0) & (jnp.abs(r - c) <= 1))
            | (((both & jnp.uint8(anti)) != 0) & (jnp.abs(r + c) <= 1)))
    blocked = (row_stop[:, None] & col_stop[None, :]) != 0
    clause = (row_clause[:, None] & col_clause[None, :]) != 0
    cell = jnp.where(blocked, jnp.uint8(BLOCKED), jnp.where(free, jnp.uint8(FREE), jnp.uint8(UNKNOWN)))
    return cell, clause.astype(jnp.uint8)


def deduce(cell, clause):
    """u8[M, M]: ``cell`` after the clause deduction: in a clause square whose cells are all FREE but one UNKNOWN
    cell, that cell is BLOCKED (one pass is the closure: a new BLOCKED cell never enables another).

    Read from each cell ``u``: ``u`` is UNKNOWN and one of the four squares holding it has a clause and its three
    other cells FREE (the window stores no clause of a square reaching outside it, so no read crosses its edge
    unmasked)."""
    read = _packed_reader({"free": cell == FREE, "has": clause != 0}, 1)
    free, has = read["free"], read["has"]
    newly = jnp.zeros(cell.shape, bool)
    for a in (0, 1):  # u is corner (a, b) of the square with top-left u - (a, b)
        for b in (0, 1):
            others = [free(i - a, j - b) for i in (0, 1) for j in (0, 1) if (i, j) != (a, b)]
            newly = newly | (has(-a, -b) & others[0] & others[1] & others[2])
    return jnp.where(newly & (cell == UNKNOWN), jnp.uint8(BLOCKED), cell)


def sense(cfg: WindowConfig, state: WindowState, obs) -> WindowState:
    """The window after the observation ``obs`` (f32[11], raw): recentred on the agent (forgetting what left),
    the observation's facts added, the clause deduction closed. The field is only reset where slots were
    forgotten (:func:`jaxnav.agents.field.relax` repairs it). One agent; vmap it."""
    centre = offset_from_obs(obs)
    state = shift(state, centre)
    cell, clause = observation_facts(cfg.size, centre, ray_steps(obs))
    cell = deduce(jnp.maximum(state.cell, cell), state.clause | clause)
    return state._replace(cell=cell, clause=state.clause | clause)


def unrolled(state: WindowState, x=None) -> np.ndarray:
    """``x`` (default ``state.cell``) [M, M] re-laid (host side) so that index ``[i, j]`` is the window's cell at
    offset ``(i - M/2, j - M/2)`` from the agent: the window in map order, for tests and pictures."""
    x = np.asarray(state.cell if x is None else x)
    m = x.shape[0]
    centre = np.asarray(state.centre)
    rows = np.mod(centre[0] - m // 2 + np.arange(m), m)
    cols = np.mod(centre[1] - m // 2 + np.arange(m), m)
    return x[np.ix_(rows, cols)]


__all__ = ["BLOCKED", "COST_FEATURES", "FREE", "UNKNOWN", "WindowConfig", "WindowState", "deduce", "edge_bits",
           "edge_list", "edge_masks", "empty_window", "move_open", "observation_facts", "sense",
           "shift", "square_known_not_free", "squares_known_not_free", "unrolled", "window_illegal"]
