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

The knowledge is held as *bit rows* (:mod:`jaxnav.agents.bits`): ``free``, ``blocked`` and ``clause`` are three
planes of ``u32[M, M / w]`` (``w = min(M, 32)`` slots a word) one above the other, and every rule above is ANDs and
ORs of toroidal reads, so each is a few word operations for 32 slots: recentring clears a slot row and a slot
column; an observation's facts are separable into a row condition (bool[M]) times a packed column word
(:func:`observation_facts`); the clause deduction and the edges (:func:`edge_words`, eight bit rows, what the
field's sweeps read) are reads at offsets up to two, rolls of the rows and rotations of the bits; the field's sweeps
test the edge bits in place. Dense and branch-free, and exact: the outputs are those of the byte-a-slot formulation
the bit rows replaced, bit for bit (tested against the NumPy twin), at 1.3-1.8x less time a step of the window and
its sweeps, from one agent to 256 (``benchmarks/README.md``). Every column condition a function needs is packed by
one reduction, and a plane read at several offsets is copied once with its wrap rows
(:func:`jaxnav.agents.bits.reader`): for one agent alone a step costs what its kernels cost to launch. ``x mod M``
is ``x & (M - 1)`` (:func:`jaxnav.agents.ring.slot_offsets`).

The ranges must be uncapped within the window (a protocol's ``range_cap``, if any, must exceed
``M/2 * sqrt 2``): a capped ray proves no stop.

Memory per agent: the three bit rows ``12 M (M / w)`` bytes, the distance field f32[M, M]
(:mod:`jaxnav.agents.field`) and the centre i32[2]: ``4 M^2 + 12 M (M / w) + 8`` bytes (4,488 B at M = 32, 17,928 B
at M = 64, 71,688 B at M = 128); with a coarse level (``WindowConfig.coarse``, :mod:`jaxnav.agents.coarse`: blocks
far past the window, what the window learnt about them kept after it forgets their cells) its ``9 C^2 + 8`` bytes
more.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.agents import bits
from jaxnav.agents.coarse import CoarseConfig, CoarseState, empty_coarse
from jaxnav.agents.memory import offset_from_obs, ray_steps
from jaxnav.agents.ring import slot_offsets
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
        """Bytes of one agent's :class:`WindowState` (the coarse level's included): the field's ``4 M^2``, three bit
        rows of ``4 M W`` (:mod:`jaxnav.agents.bits`) and the centre's 8."""
        words = bits.layout(self.size)[1]
        return 4 * self.size * self.size + 12 * self.size * words + 8 + self.coarse.bytes_per_agent()


FREE_PLANE, BLOCKED_PLANE, CLAUSE_PLANE = 0, 1, 2  # the planes of WindowState.known


class WindowState(NamedTuple):
    """One agent's window (see the module docstring); batched agents add a leading axis. The knowledge is held as
    three planes of bit rows (:mod:`jaxnav.agents.bits`, ``W = M / min(M, 32)`` words a row), one array so that a
    read at an offset copies it once for all three; :attr:`cell` and :attr:`clause` give it one byte a slot."""

    known: jax.Array  # u32[3 M, W]: bits.planes of the slot's cell known FREE, known BLOCKED (never both), and of
    #                   the square with the slot's cell as top-left known not all free (a clause: a stop)
    field: jax.Array  # f32[M, M]: the distance-to-goal field (jaxnav.agents.field); inf = no path known
    centre: jax.Array  # i32[2]: the agent's goal-relative cell at the last update (the window's centre)
    coarse: CoarseState | None = None  # the coarse level (jaxnav.agents.coarse) when the config has one

    @property
    def free_bits(self):
        return bits.plane(self.known, FREE_PLANE, self.field.shape[-1])

    @property
    def blocked_bits(self):
        return bits.plane(self.known, BLOCKED_PLANE, self.field.shape[-1])

    @property
    def clause_bits(self):
        return bits.plane(self.known, CLAUSE_PLANE, self.field.shape[-1])

    @property
    def cell(self):
        """u8[..., M, M]: UNKNOWN / FREE / BLOCKED of the cell in each slot."""
        return jnp.where(bits.unpack(self.blocked_bits), jnp.uint8(BLOCKED),
                         jnp.where(bits.unpack(self.free_bits), jnp.uint8(FREE), jnp.uint8(UNKNOWN)))

    @property
    def clause(self):
        """u8[..., M, M]: 1 where the square with the slot's cell as top-left is known not all free."""
        return bits.unpack(self.clause_bits).astype(jnp.uint8)


def empty_window(cfg: WindowConfig) -> WindowState:
    """The window at a path start: everything unknown, no distance known."""
    m = cfg.size
    coarse = empty_coarse(cfg.coarse) if cfg.coarse.on else None
    return WindowState(bits.planes(*[bits.zeros(m)] * 3), jnp.full((m, m), jnp.inf, jnp.float32),
                       jnp.zeros(2, jnp.int32), coarse)


# ---------------------------------------------------------------------------- the knowledge rule (the ring's geometry:
# jaxnav.agents.ring, shared with the coarse level)


def square_known_not_free(blocked_at, free_at, clause_at, a: int, b: int):
    """The square with top-left ``u + (a, b)`` is known not all free (knowledge.py's rule), for every ``u``.

    ``blocked_at(a, b)`` / ``free_at(a, b)`` / ``clause_at(a, b)`` read whether the cell at ``u + (a, b)`` is known
    BLOCKED / FREE and whether the square with that top-left has a clause: bool arrays, or bit rows (the rule is
    ANDs and ORs only). The reads are correct for squares inside the window: a read that crosses the window's edge
    is always masked by a clause flag, and the window stores no clause of a square reaching outside it."""
    blocked = _any([blocked_at(a + i, b + j) for i in (0, 1) for j in (0, 1)])
    up = clause_at(a - 1, b) & free_at(a - 1, b) & free_at(a - 1, b + 1)
    down = clause_at(a + 1, b) & free_at(a + 2, b) & free_at(a + 2, b + 1)
    left = clause_at(a, b - 1) & free_at(a, b - 1) & free_at(a + 1, b - 1)
    right = clause_at(a, b + 1) & free_at(a, b + 2) & free_at(a + 1, b + 2)
    return blocked | clause_at(a, b) | up | down | left | right


def _any(parts):
    """The elementwise OR of a list of arrays."""
    out = parts[0]
    for p in parts[1:]:
        out = out | p
    return out


def move_open(blocked_at, free_at, clause_at) -> list:
    """8 bool[...]: move ``k`` from ``u`` is not known illegal (knowledge.py's rule; no window bounds; the readers
    of :func:`square_known_not_free`, bool arrays)."""
    own_free = ~blocked_at(0, 0)
    out = []
    for k in range(NUM_MOVES):
        dr, dc = int(DROW[k]), int(DCOL[k])
        if IS_DIAGONAL[k]:
            out.append(~square_known_not_free(blocked_at, free_at, clause_at, min(0, dr), min(0, dc)))
        else:
            out.append(own_free & ~blocked_at(dr, dc))
    return out


def _readers(known, reach: int):
    """The three readers of :func:`square_known_not_free` on the planes ``known`` (u32[3 M, W]; toroidal, rows
    within ``reach``), all from one copy."""
    size = known.shape[-2] // 3
    at = bits.reader(known, reach, size)
    return tuple((lambda a, b, i=i: bits.plane(at(a, b), i, size)) for i in (BLOCKED_PLANE, FREE_PLANE, CLAUSE_PLANE))


def edge_words(state: WindowState):
    """u32[8 M, W]: :func:`jaxnav.agents.bits.planes` of move ``k`` from each slot's cell being an edge of the
    window's graph (both ends inside the window, not known illegal), ``k`` = 0 .. 7."""
    m = state.field.shape[-1]
    half = m // 2
    orow, ocol = slot_offsets(m, state.centre)
    blocked_at, free_at, clause_at = _readers(state.known, 2)
    shifted = ocol[None, :] + jnp.arange(-1, 2, dtype=jnp.int32)[:, None]
    inside = bits.pack_columns((shifted >= -half) & (shifted < half))  # u32[3, W]: the column on, for dc = -1, 0, 1
    out = []
    for k in range(NUM_MOVES):
        dr, dc = int(DROW[k]), int(DCOL[k])
        if IS_DIAGONAL[k]:
            edge = bits.invert(square_known_not_free(blocked_at, free_at, clause_at, min(0, dr), min(0, dc)))
        else:
            edge = bits.invert(blocked_at(0, 0) | blocked_at(dr, dc))
        r = orow + dr
        out.append(bits.select_rows((r >= -half) & (r < half), edge & inside[dc + 1]))
    return bits.planes(*out)


def edge_list(state: WindowState) -> list:
    """8 bool[M, M]: move ``k`` from the cell in each slot is an edge of the window's graph (:func:`edge_words`
    unpacked)."""
    words = edge_words(state)
    return [bits.unpack(bits.plane(words, k, state.field.shape[-1])) for k in range(NUM_MOVES)]


def edge_bits(state: WindowState):
    """u8[M, M]: :func:`edge_list` packed as one byte a slot, bit ``k`` set where move ``k`` is an edge."""
    out = jnp.zeros(state.field.shape[-2:], jnp.uint8)
    for k, edge in enumerate(edge_list(state)):
        out = out | jnp.where(edge, jnp.uint8(1 << k), jnp.uint8(0))
    return out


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
    m = state.field.shape[-1]
    half = m // 2
    new_r, new_c = slot_offsets(m, centre)
    old_r, old_c = slot_offsets(m, state.centre)
    keep_r = new_r + centre[0] == old_r + state.centre[0]  # the slot row describes the same cell row
    keep_c = new_c + centre[1] == old_c + state.centre[1]
    limit = jnp.asarray([half, half, half - 1], jnp.int32)[:, None]  # a clause square's top-left: not the last line
    rows = keep_r[None, :] & (new_r[None, :] < limit)  # bool[3, M]: per plane
    words = bits.pack_columns(keep_c[None, :] & (new_c[None, :] < limit))  # u32[3, W]
    field = jnp.where(keep_r[:, None] & keep_c[None, :], state.field, jnp.float32(jnp.inf))
    known = bits.planes(*[bits.select_rows(rows[i], bits.plane(state.known, i, m) & words[i]) for i in range(3)])
    return state._replace(known=known, field=field, centre=jnp.asarray(centre, jnp.int32))


def observation_facts(size: int, centre, steps):
    """u32[3 M, W], the planes of :attr:`WindowState.known`: what ``steps`` (i32[8], the legal moves along each ray)
    sensed at the window's centre prove about the window's cells (ring layout; before the clause deduction).

    Every condition is separable: with ``(r, c)`` a slot's offset from the centre and ``(a, b) = (r dr, c dc)``,
    ray ``k``'s cells are ``a, b`` in ranges of their own (orthogonal: ``a = 0`` and ``1 <= b <= n``, or the
    transpose; diagonal: ``0 <= a, b <= n``) and, for a diagonal, ``|a - b| <= 1`` (``|r - c| <= 1`` for SE / NW,
    ``|r + c| <= 1`` for SW / NE: three slots a row; ``max(a, b) >= 1`` only excludes the own cell, FREE anyway); a
    stop cell or a clause square's top-left is one row times one column. So each ray's facts are a row condition
    (bool[M]) selecting a packed column word (:func:`jaxnav.agents.bits.select_rows`): a few word operations a row."""
    half = size // 2
    orow, ocol = slot_offsets(size, centre)
    # Each fact is "t in [lo, hi]" on the rows times the same on the columns, t an offset times a sign. Rows of the
    # tables below: the eight rays' free cells, their stop cells, their clause squares, the own cell; an empty
    # range (lo > hi) where a ray has no fact of that kind. All column conditions are one expression, packed by
    # one reduction (a stack of separately computed conditions is a kernel each).
    dr, dc, diag = np.asarray(DROW), np.asarray(DCOL), np.asarray(IS_DIAGONAL)
    n = steps.astype(jnp.int32)
    empty_lo, empty_hi = jnp.ones(NUM_MOVES, jnp.int32), jnp.zeros(NUM_MOVES, jnp.int32)  # lo > hi: no fact
    own = jnp.zeros(1, jnp.int32)  # the own cell: t = 0 on both axes
    top, left = jnp.minimum(n * dr, (n + 1) * dr), jnp.minimum(n * dc, (n + 1) * dc)  # the stopped squares
    whole = (top < half - 1) & (left < half - 1) & (top >= -half) & (left >= -half)

    def ranges(d, corner):  # (sign i32[25], lo i32[25], hi i32[25]) of one axis: d its steps, corner the clauses'
        line = d == 0  # an orthogonal ray along the other axis: t = the offset itself, only t = 0
        sign = np.concatenate([np.where(line, 1, d), np.where(line, 1, d), np.ones(NUM_MOVES, int), [1]])
        free_lo = jnp.where(line, 0, jnp.where(diag, 0, 1))
        free_hi = jnp.where(line, 0, n)
        stop_lo = jnp.where(diag, empty_lo, jnp.where(line, 0, n + 1))
        stop_hi = jnp.where(diag, empty_hi, jnp.where(line, 0, n + 1))
        clause_lo = jnp.where(diag & whole, corner, empty_lo)
        clause_hi = jnp.where(diag & whole, corner, empty_hi)
        lo = jnp.concatenate([free_lo, stop_lo, clause_lo, own])
        hi = jnp.concatenate([free_hi, stop_hi, clause_hi, own])
        return jnp.asarray(sign, jnp.int32), lo, hi

    def conditions(offset, d, corner):  # bool[25, M]
        sign, lo, hi = ranges(d, corner)
        t = offset[None, :] * sign[:, None]
        return (t >= lo[:, None]) & (t <= hi[:, None])

    row_ok = conditions(orow, dr, top)
    col_words = bits.pack_columns(conditions(ocol, dc, left))  # u32[25, W]
    facts = [bits.zeros(size) for _ in range(3)]  # free, stop, clause
    for i in range(3 * NUM_MOVES + 1):
        kind, k = (i // NUM_MOVES, i % NUM_MOVES) if i < 3 * NUM_MOVES else (0, None)
        fact = bits.select_rows(row_ok[i], col_words[i])
        if kind == 0 and k is not None and diag[k]:  # |r - c| <= 1 (SE / NW) or |r + c| <= 1 (SW / NE)
            band = bits.zeros(size)  # the slots with c = r - 1, r, r + 1 or -r - 1, -r, 1 - r
            for delta in (-1, 0, 1):
                c = (orow if dr[k] == dc[k] else -orow) + delta
                band = band | bits.one_bit(size, (c + centre[1]) & (size - 1), (c >= -half) & (c < half))
            fact = fact & band
        facts[kind] = facts[kind] | fact
    free, stop, clause = facts
    return bits.planes(free & bits.invert(stop), stop, clause)


def deduce(known):
    """u32[3 M, W]: the planes ``known`` after the clause deduction: in a clause square whose cells are all FREE but
    one UNKNOWN cell, that cell is BLOCKED (one pass is the closure: a new BLOCKED cell never enables another).

    Read from each cell ``u``: ``u`` is UNKNOWN and one of the four squares holding it has a clause and its three
    other cells FREE (the window stores no clause of a square reaching outside it, so no read crosses its edge
    unmasked)."""
    size = known.shape[-2] // 3
    free, blocked, clause = (bits.plane(known, i, size) for i in (FREE_PLANE, BLOCKED_PLANE, CLAUSE_PLANE))
    at = bits.reader(known, 1, size)
    newly = bits.zeros(free.shape[-2])
    for a in (0, 1):  # u is corner (a, b) of the square with top-left u - (a, b)
        for b in (0, 1):
            others = [bits.plane(at(i - a, j - b), FREE_PLANE, size) for i in (0, 1) for j in (0, 1)
                      if (i, j) != (a, b)]
            newly = newly | (bits.plane(at(-a, -b), CLAUSE_PLANE, size) & others[0] & others[1] & others[2])
    return bits.planes(free, blocked | (newly & bits.invert(free | blocked)), clause)


def sense(cfg: WindowConfig, state: WindowState, obs) -> WindowState:
    """The window after the observation ``obs`` (f32[11], raw): recentred on the agent (forgetting what left),
    the observation's facts added, the clause deduction closed. The field is only reset where slots were
    forgotten (:func:`jaxnav.agents.field.relax` repairs it). One agent; vmap it."""
    with jax.named_scope("window.sense"):  # names the kernels in a profile (benchmarks/kernel_profile.py)
        centre = offset_from_obs(obs)
        state = shift(state, centre)
        fresh = observation_facts(cfg.size, centre, ray_steps(obs))
        # knowledge.py's max(old, new): BLOCKED over FREE over UNKNOWN
        blocked = state.blocked_bits | bits.plane(fresh, BLOCKED_PLANE, cfg.size)
        free = (state.free_bits | bits.plane(fresh, FREE_PLANE, cfg.size)) & bits.invert(blocked)
        known = bits.planes(free, blocked, state.clause_bits | bits.plane(fresh, CLAUSE_PLANE, cfg.size))
        # materialised once: XLA would otherwise compute the planes again for each consumer's layout
        return state._replace(known=jax.lax.optimization_barrier(deduce(known)))


def unrolled(state: WindowState, x=None) -> np.ndarray:
    """``x`` (default ``state.cell``) [M, M] re-laid (host side) so that index ``[i, j]`` is the window's cell at
    offset ``(i - M/2, j - M/2)`` from the agent: the window in map order, for tests and pictures."""
    x = np.asarray(state.cell if x is None else x)
    m = x.shape[0]
    centre = np.asarray(state.centre)
    rows = np.mod(centre[0] - m // 2 + np.arange(m), m)
    cols = np.mod(centre[1] - m // 2 + np.arange(m), m)
    return x[np.ix_(rows, cols)]


__all__ = ["BLOCKED", "BLOCKED_PLANE", "CLAUSE_PLANE", "COST_FEATURES", "FREE", "FREE_PLANE", "UNKNOWN",
           "WindowConfig", "WindowState", "deduce", "edge_bits", "edge_list", "edge_masks", "edge_words",
           "empty_window", "move_open", "observation_facts", "sense", "shift", "square_known_not_free",
           "unrolled", "window_illegal"]
