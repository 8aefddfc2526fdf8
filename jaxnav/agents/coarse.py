"""The coarse level of the planner's memory: blocks of cells far past the fine window, and a distance field over them.

The fine window (:mod:`jaxnav.agents.window`) knows the cells around the agent exactly and forgets a cell once it
leaves. The coarse level keeps, for every ``b x b`` block of goal-relative cells (block ``B = q >> log2 b``, i.e.
``floor(q / b)``) in a ``C x C`` ring of blocks around the agent's block (``C b`` cells a side: 256 at ``C = 32``,
``b = 8``), two things the fine window learnt while the block lay wholly inside it:

- ``blocked``: how many of its cells are known blocked (the most any fine window held: a count only grows);
- ``memory``: the block's distance to the goal as the fine field last had it (the least field value over its
  cells, where finite; inf until the block was seen). A dead end the agent explored keeps the high distance the
  fine field found for it after the fine window has forgotten its walls: the memory is a learned heuristic at
  block resolution, as LRTA*'s table is one at cell resolution (:mod:`jaxnav.planning.planners`).

A block leaves the ring (and is forgotten) only when it is ``C/2`` blocks from the agent's.

**The coarse field** ``D_c`` f32[C, C] is a distance-to-goal over the block graph, in cells: every move between two
blocks of the ring is an edge (what lies inside a block is unknown at this level: the free-space assumption, one
level up), costing ``cost_k * w(u)`` with ``w(u) = b (1 + wall_cost * blocked(u) / b^2)`` at its start block ``u``
(a block found full of walls is dear). Sources: the goal's block (0) when it lies in the ring, and every border
block of the ring at ``b`` times its octile block distance to the goal's block (as the fine field's
``border="all"``). The operator is the fine field's (:mod:`jaxnav.agents.field`: Jacobi, values rise as well as fall,
``bound`` against counting to infinity) with the memory as a floor::

    D_c'(u) = max(memory(u), min(src(u), min_k cost_k w(u) + D_c(u + k)))   (inf above bound, before the floor)

repaired by ``sweeps`` sweeps a step, warm-started from the last step; it converges to the fixed point of that
operator (tested against a Dijkstra twin on the same block graph, floors included).

**The border condition of the fine field.** A fine border cell ``q`` starts at ``max(octile(q), D_c(B(q)))`` instead
of ``octile(q)`` (:func:`border_values`; ``octile(q)`` while its block has no finite coarse distance yet): the fine
field is exact inside the window and, past its edge, follows the coarse field round what the agent has learnt.

Work a step: the fine window's cells reduced per aligned group of ``b x b`` slots (one pass over ``M^2``, a reshape),
a ``(M/b - 1)^2`` patch of the ring written, and ``sweeps`` passes over ``C^2`` blocks: at ``C = 32`` one coarse
sweep touches as many slots as one sweep of a 32-cell fine window, and reaches 8x as far.

Memory per agent: ``blocked`` u8[C, C], ``memory`` and ``field`` f32[C, C], ``centre`` i32[2]: ``9 C^2 + 8`` bytes
(9,224 B at ``C = 32``). The slow twin is :class:`jaxnav.testing.window.NumpyCoarse`.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.agents.ring import inside_window, slot_offsets, wrap_reader
from jaxnav.errors import ConfigError
from jaxnav.moves import DCOL, DROW, NUM_MOVES, SQRT2, STEP_COST

BLOCKS = (4, 8)  # the block sides b allowed (powers of two; b^2 <= 64 fits the u8 counts)
MIN_SIZE, MAX_SIZE = 8, 256
_COST = np.asarray(STEP_COST, np.float32)
_BLOCKED = 2  # jaxnav.agents.window.BLOCKED (not imported: window imports this module)


@dataclasses.dataclass(frozen=True)
class CoarseConfig:
    """Static settings of the coarse level (hashable); ``size = 0``: no coarse level."""

    size: int = 0  # C: blocks a side of the coarse ring (a power of two, 8 .. 256); 0: off
    block: int = 8  # b: cells a block side (4 or 8; the fine window's size, a power of two >= 16, is a multiple)
    sweeps: int = 2  # coarse Jacobi sweeps a step (>= 1)
    wall_cost: float = 1.0  # a block's moves cost (1 + wall_cost * known-blocked share) times their length in cells

    @property
    def on(self) -> bool:
        return self.size > 0

    def validate(self, fine: int) -> CoarseConfig:
        """Raise a one-line ConfigError naming the first bad key (``fine``: the fine window's size M); return self."""
        c, b = self.size, self.block
        if isinstance(c, bool) or not isinstance(c, int) or (c != 0 and (not MIN_SIZE <= c <= MAX_SIZE or c & (c - 1))):
            raise ConfigError(f"window.coarse.size must be 0 (off) or a power of two in [{MIN_SIZE}, {MAX_SIZE}], "
                              f"got {c!r}")
        if isinstance(b, bool) or b not in BLOCKS:
            raise ConfigError(f"window.coarse.block must be one of {', '.join(map(str, BLOCKS))}, got {b!r}")
        if isinstance(self.sweeps, bool) or not isinstance(self.sweeps, int) or self.sweeps < 1:
            raise ConfigError(f"window.coarse.sweeps must be an integer >= 1, got {self.sweeps!r}")
        w = self.wall_cost
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not np.isfinite(w) or w < 0:
            raise ConfigError(f"window.coarse.wall_cost must be a finite number >= 0, got {w!r}")
        if c and c < fine // b + 2:
            raise ConfigError(f"window.coarse.size = {c} must be at least window.size / block + 2 = {fine // b + 2} "
                              f"(the ring must hold the fine window's blocks)")
        return self

    def bytes_per_agent(self) -> int:
        """Bytes of one agent's :class:`CoarseState` (0 when off)."""
        return 9 * self.size * self.size + 8 if self.on else 0


class CoarseState(NamedTuple):
    """One agent's coarse level (module docstring); batched agents add a leading axis."""

    blocked: jax.Array  # u8[C, C]: known-blocked cells of the block in each slot (the most a fine window held)
    memory: jax.Array  # f32[C, C]: the block's distance to the goal as the fine field last had it; inf = never seen
    field: jax.Array  # f32[C, C]: the coarse field (cells to the goal over the block graph); inf = none known
    centre: jax.Array  # i32[2]: the agent's goal-relative block at the last update


def empty_coarse(cfg: CoarseConfig) -> CoarseState:
    """The coarse level at a path start: nothing known."""
    c = cfg.size
    inf = jnp.full((c, c), jnp.inf, jnp.float32)
    return CoarseState(jnp.zeros((c, c), jnp.uint8), inf, inf, jnp.zeros(2, jnp.int32))


def block_of(cfg: CoarseConfig, q):
    """i32[...]: the block of goal-relative cell coordinates ``q`` (``floor(q / b)``, an arithmetic shift)."""
    return jnp.right_shift(jnp.asarray(q, jnp.int32), jnp.int32(int(cfg.block).bit_length() - 1))


def shift(cfg: CoarseConfig, state: CoarseState, centre) -> CoarseState:
    """The ring recentred on block ``centre`` (i32[2]): every slot whose block changed is forgotten (0, inf, inf)."""
    new_r, new_c = slot_offsets(cfg.size, centre)
    old_r, old_c = slot_offsets(cfg.size, state.centre)
    keep = ((new_r + centre[0] == old_r + state.centre[0])[:, None]
            & (new_c + centre[1] == old_c + state.centre[1])[None, :])
    inf = jnp.float32(jnp.inf)
    return CoarseState(blocked=jnp.where(keep, state.blocked, jnp.uint8(0)), memory=jnp.where(keep, state.memory, inf),
                       field=jnp.where(keep, state.field, inf), centre=jnp.asarray(centre, jnp.int32))


def absorb(cfg: CoarseConfig, state: CoarseState, cell, field, cell_centre) -> CoarseState:
    """``state`` (already recentred) with what the fine window holds about the blocks wholly inside it: their
    known-blocked counts max-merged, their least fine field value (where finite) as their memory.

    ``cell`` u8[M, M] and ``field`` f32[M, M] are the fine window's ring, centred on goal-relative cell
    ``cell_centre`` i32[2]. The blocks wholly inside are ``first + 1 .. first + M/b - 1`` on each axis (``first``:
    the block of the window's top-left cell); block ``B``'s cells fill the aligned group ``B mod (M/b)`` of ``b``
    slot rows (columns) of the ring, so one reshape reduces every group at once."""
    m, b = cell.shape[0], cfg.block
    g = m // b
    blocked = (cell == _BLOCKED).reshape(g, b, g, b).sum(axis=(1, 3), dtype=jnp.int32)  # i32[g, g] per group
    least = field.reshape(g, b, g, b).min(axis=(1, 3))
    first = block_of(cfg, cell_centre - m // 2)
    blocks = first[:, None] + jnp.arange(1, g, dtype=jnp.int32)[None, :]  # i32[2, g - 1]: the blocks wholly inside
    groups = blocks & jnp.int32(g - 1)
    slots = blocks & jnp.int32(cfg.size - 1)
    counts = blocked[groups[0][:, None], groups[1][None, :]].astype(jnp.uint8)
    seen = least[groups[0][:, None], groups[1][None, :]]
    at = (slots[0][:, None], slots[1][None, :])
    old_memory = state.memory[at]
    return state._replace(
        blocked=state.blocked.at[at].set(jnp.maximum(state.blocked[at], counts), unique_indices=True),
        memory=state.memory.at[at].set(jnp.where(jnp.isfinite(seen), seen, old_memory), unique_indices=True))


def weights(cfg: CoarseConfig, blocked):
    """f32[C, C]: ``b * (1 + wall_cost * n / b^2)`` of each slot's block (its moves' price per unit of length)."""
    b = cfg.block
    share = jnp.float32(cfg.wall_cost / (b * b)) * blocked.astype(jnp.float32)
    return (jnp.float32(1.0) + share) * jnp.float32(b)


def octile_blocks(rows, cols):
    """f32[...]: the octile distance of block offsets ``(rows, cols)`` from the goal's block, in blocks."""
    a, b = jnp.abs(rows).astype(jnp.float32), jnp.abs(cols).astype(jnp.float32)
    return jnp.maximum(a, b) + jnp.float32(SQRT2 - 1.0) * jnp.minimum(a, b)


def sources(cfg: CoarseConfig, state: CoarseState):
    """f32[C, C]: 0 on the goal's block when it lies in the ring, ``b`` times the octile block distance to it on the
    ring's border blocks; inf elsewhere."""
    half = cfg.size // 2
    orow, ocol = slot_offsets(cfg.size, state.centre)
    br, bc = (orow + state.centre[0])[:, None], (ocol + state.centre[1])[None, :]
    oct_ = jnp.float32(cfg.block) * octile_blocks(br, bc)
    edge = ((orow == -half) | (orow == half - 1))[:, None] | ((ocol == -half) | (ocol == half - 1))[None, :]
    return jnp.where(edge | ((br == 0) & (bc == 0)), oct_, jnp.float32(jnp.inf))


def bound(cfg: CoarseConfig, centre):
    """f32[]: past this a swept coarse value is unreachable (inf): more than the largest source (a border block's)
    plus the costliest simple path through the ring."""
    c, b = cfg.size, cfg.block
    far = (jnp.abs(centre[0]) + jnp.abs(centre[1]) + c).astype(jnp.float32)  # >= any border block's octile
    span = jnp.float32(SQRT2 * c * c * (1.0 + cfg.wall_cost))
    return jnp.float32(b) * (jnp.float32(SQRT2) * far + span)


def _sweep_fn(cfg: CoarseConfig, state: CoarseState):
    """The coarse operator (module docstring), its sources, weights and floors fixed. Every move that stays in the
    ring is an edge: a row and a column condition on the slots' offsets, fused into the sweep."""
    half = cfg.size // 2
    orow, ocol = slot_offsets(cfg.size, state.centre)
    src = sources(cfg, state)
    w = weights(cfg, state.blocked)
    limit = bound(cfg, state.centre)
    floor = jnp.where(jnp.isfinite(state.memory), state.memory, -jnp.float32(jnp.inf))  # -inf: no floor
    inf = jnp.float32(jnp.inf)

    def sweep(d):
        read = wrap_reader(d, 1)  # padded once, read by eight slices
        best = src
        for k in range(NUM_MOVES):
            dr, dc = int(DROW[k]), int(DCOL[k])
            cand = jnp.where(inside_window(orow, ocol, dr, dc, half), _COST[k] * w + read(dr, dc), inf)
            best = jnp.where(cand < best, cand, best)
        best = jnp.where(best > limit, inf, best)
        return jnp.where(floor > best, floor, best)  # max(memory, best); best = inf stays inf

    return sweep


def relax(cfg: CoarseConfig, state: CoarseState, sweeps: int | None = None) -> CoarseState:
    """``state`` with ``sweeps`` (static, default ``cfg.sweeps``) sweeps of the coarse operator."""
    count = cfg.sweeps if sweeps is None else sweeps
    if count == 0:
        return state
    sweep = _sweep_fn(cfg, state)
    return state._replace(field=jax.lax.fori_loop(0, count, lambda _, d: sweep(d), state.field))


def converge(cfg: CoarseConfig, state: CoarseState, max_sweeps: int | None = None) -> CoarseState:
    """``state`` with its field swept until it no longer changes (at most ``max_sweeps``, default ``4 C^2``)."""
    sweep = _sweep_fn(cfg, state)
    limit = 4 * cfg.size * cfg.size if max_sweeps is None else max_sweeps

    def cond(carry):
        i, d, prev = carry
        return (i < limit) & jnp.any(d != prev)

    def body(carry):
        i, d, _ = carry
        return i + 1, sweep(d), d

    _, d, _ = jax.lax.while_loop(cond, body, (jnp.int32(1), sweep(state.field), state.field))
    return state._replace(field=d)


def update(cfg: CoarseConfig, state: CoarseState, cell, field, cell_centre) -> CoarseState:
    """One step of the coarse level after the fine window sensed: recentre on the agent's block, absorb the fine
    window (:func:`absorb`), sweep. One agent; vmap it."""
    state = shift(cfg, state, block_of(cfg, cell_centre))
    return relax(cfg, absorb(cfg, state, cell, field, cell_centre))


def border_values(cfg: CoarseConfig, state: CoarseState, fine_size: int, cell_centre):
    """``(top f32[M], bottom f32[M], left f32[M], right f32[M])``: the coarse distance of the block of each cell on the
    fine window's four border lines (top / bottom by slot column, left / right by slot row); inf where none is
    known. Four line reads of the ring, not a gather per fine slot."""
    m, half = fine_size, fine_size // 2
    idx = jnp.arange(m, dtype=jnp.int32)
    mask, cmask = jnp.int32(m - 1), jnp.int32(cfg.size - 1)
    orow = ((idx - cell_centre[0] + half) & mask) - half
    ocol = ((idx - cell_centre[1] + half) & mask) - half
    slot_r = block_of(cfg, cell_centre[0] + orow) & cmask  # i32[M]: the coarse slot row of each fine slot row
    slot_c = block_of(cfg, cell_centre[1] + ocol) & cmask
    top_r, bottom_r = block_of(cfg, cell_centre[0] - half) & cmask, block_of(cfg, cell_centre[0] + half - 1) & cmask
    left_c, right_c = block_of(cfg, cell_centre[1] - half) & cmask, block_of(cfg, cell_centre[1] + half - 1) & cmask
    d = state.field
    return d[top_r][slot_c], d[bottom_r][slot_c], d[:, left_c][slot_r], d[:, right_c][slot_r]


__all__ = ["BLOCKS", "CoarseConfig", "CoarseState", "absorb", "block_of", "border_values", "bound", "converge",
           "empty_coarse", "octile_blocks", "relax", "shift", "sources", "update", "weights"]
