"""The memory of a memory agent: what its eight ranges proved and where it has been, kept in its JAX carry.

The agent sees only the 11-input observation, but that fixes its position relative to the goal: the goal
angle ``a = atan2(drow, dcol)`` and distance ``d`` give ``(drow, dcol) = (round(d sin a), round(d cos a))``
(exact in f32 for offsets up to 1,000; tested), so the agent's goal-relative cell is
``p = -(drow, dcol)`` (:func:`offset_from_obs`). The memory is indexed by ``p``: a toroidal grid of
``M x M`` slots (slot ``p mod M``), each slot holding

- ``cell``: u8, UNKNOWN (0) / FREE (1) / BLOCKED (2) (BLOCKED means "not enterable": blocked or off the map);
- ``visits``: u8, how many steps the agent has stood on the cell (saturating at :data:`VISIT_SAT`);
- ``tag``: u8, which ``M x M`` tile of goal-relative space the slot currently describes
  (``(p_row // M mod 16) * 16 + (p_col // M mod 16)``), so a slot reused for a far cell forgets the old
  one instead of mixing them; reads check the tag, so stale slots read as unknown and unvisited.

One step (:func:`update`): each range ``k`` gives ``n_k`` legal moves (range / step length); within
``radius`` cells along the ray the memory records exactly what :mod:`jaxnav.planning.knowledge` says the
observation proves, and nothing more: the ray cells ``1 .. n_k`` are FREE, on a diagonal ray also the two
side cells of every successful step, and on an orthogonal ray the stop cell ``n_k + 1`` is BLOCKED. A
stopped *diagonal* ray only proves that one of three cells is blocked, so it records nothing (the
knowledge map's clause is not kept here). The own cell is FREE and its visit count goes up. Facts only
grow (FREE and BLOCKED never conflict on one map), so they merge by ``max``; a scatter of
``1 + 16 * radius`` slots per step. Ranges are assumed uncapped up to ``radius`` steps (a protocol's
``range_cap``, if any, must exceed ``radius * sqrt 2``).

The read (:func:`read_crop`): an egocentric ``K x K`` crop around ``p``: known-free, known-blocked and
``min(visits, visit_cap) / visit_cap`` per cell, f32[3 K^2] (channel-major), the features the network
sees beside its usual inputs; ``goal_channel`` adds a fourth channel, 1 on the goal cell (the crop's cell at
goal offset 0, where it lies inside the crop), so the network sees the goal in the same frame as the map.
:func:`sequence_features` computes them along a batch of training sequences (a scan, no gradient: the
features are a fixed function of the observation history).

Memory per agent: ``3 M^2`` bytes (3,072 B at M = 32; 12,288 B at M = 64) plus the network's carry.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.errors import InputError
from jaxnav.moves import DCOL, DROW, IS_DIAGONAL, NUM_MOVES, STEP_COST
from jaxnav.sim.policy import restart_where
from jaxnav.sim.sensing import ANGLE, DISTANCE, RANGE_SLICE

UNKNOWN, FREE, BLOCKED = 0, 1, 2
VISIT_SAT = 255  # visit counts saturate here (u8)
CHANNELS = 3  # known-free, known-blocked, visits
TILE_BITS = 4  # the tag keeps 4 bits of each tile coordinate: tiles alias only 16 M cells apart

# Entry kinds of the static update table.
_RAY, _SIDE, _SELF = 0, 1, 2


@dataclasses.dataclass(frozen=True)
class MemoryConfig:
    """Static settings of the memory (hashable)."""

    grid: int = 32  # M: the toroidal grid is M x M slots
    crop: int = 7  # K: the egocentric crop read each step is K x K (odd)
    radius: int = 5  # rays are recorded up to this many cells from the agent (>= crop // 2)
    visit_cap: int = 4  # the visit feature is min(visits, visit_cap) / visit_cap
    goal_channel: bool = False  # a fourth crop channel: 1 on the goal cell (where the offset puts it), else 0

    def validate(self) -> None:
        """Raise InputError naming the first bad field."""
        if self.crop < 1 or self.crop % 2 == 0:
            raise InputError(f"memory.crop must be a positive odd integer, got {self.crop}")
        if self.radius < 1:
            raise InputError(f"memory.radius must be >= 1, got {self.radius}")
        if self.grid < max(self.crop, 2 * self.radius + 1) or self.grid > 4096:
            raise InputError(f"memory.grid must be at least max(crop, 2 radius + 1) and at most 4096, got {self.grid}")
        if not 1 <= self.visit_cap <= VISIT_SAT:
            raise InputError(f"memory.visit_cap must be in [1, {VISIT_SAT}], got {self.visit_cap}")

    def feature_size(self) -> int:
        """The width of :func:`read_crop`'s output: 3 K^2 (4 K^2 with the goal channel)."""
        return (CHANNELS + int(self.goal_channel)) * self.crop * self.crop

    def bytes_per_agent(self) -> int:
        """Bytes of one agent's memory state (three u8[M, M] grids)."""
        return CHANNELS * self.grid * self.grid


class MemoryState(NamedTuple):
    """One agent's memory (see the module docstring); batched agents add a leading axis."""

    cell: jax.Array  # u8[M, M]: UNKNOWN / FREE / BLOCKED
    visits: jax.Array  # u8[M, M]: steps spent on the cell (saturating)
    tag: jax.Array  # u8[M, M]: the tile the slot describes


def empty_memory(cfg: MemoryConfig) -> MemoryState:
    """The memory at a path start: everything unknown and unvisited."""
    zeros = jnp.zeros((cfg.grid, cfg.grid), jnp.uint8)
    return MemoryState(zeros, zeros, zeros)


def update_table(radius: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The static update entries: ``(offset i32[E, 2], ray i32[E], step i32[E], kind i32[E])``, E = 1 + 16 radius.

    Entry ``e`` is the cell ``p + offset[e]``; ``kind`` is _RAY (cell ``step`` along ray ``ray``), _SIDE (a
    side cell of step ``step`` of a diagonal ray) or _SELF (the own cell).
    """
    offset, ray, step, kind = [(0, 0)], [0], [0], [_SELF]
    for k in range(NUM_MOVES):
        dr, dc = int(DROW[k]), int(DCOL[k])
        for i in range(1, radius + 1):
            offset.append((i * dr, i * dc))
            ray.append(k)
            step.append(i)
            kind.append(_RAY)
            if IS_DIAGONAL[k]:
                for side in ((dr, 0), (0, dc)):
                    offset.append(((i - 1) * dr + side[0], (i - 1) * dc + side[1]))
                    ray.append(k)
                    step.append(i)
                    kind.append(_SIDE)
    return (np.asarray(offset, np.int32), np.asarray(ray, np.int32), np.asarray(step, np.int32),
            np.asarray(kind, np.int32))


def offset_from_obs(obs):
    """i32[2]: the agent's cell relative to the goal, ``pos - goal``, from the raw observation f32[11]."""
    angle, distance = obs[ANGLE], obs[DISTANCE]
    drow = jnp.round(distance * jnp.sin(angle))
    dcol = jnp.round(distance * jnp.cos(angle))
    return -jnp.stack([drow, dcol]).astype(jnp.int32)


def ray_steps(obs):
    """i32[8]: the number of legal moves along each ray, from the ranges of the raw observation."""
    step = jnp.asarray(STEP_COST, jnp.float32)
    return jnp.floor(obs[RANGE_SLICE] / step + 0.01).astype(jnp.int32)


def _slot_and_tag(cfg: MemoryConfig, cells):
    """``(row i32[...], col i32[...], tag u8[...])`` of goal-relative cells i32[..., 2]."""
    grid = cfg.grid
    mask = (1 << TILE_BITS) - 1
    tile_r = jnp.floor_divide(cells[..., 0], grid) & mask
    tile_c = jnp.floor_divide(cells[..., 1], grid) & mask
    tag = (tile_r * (1 << TILE_BITS) + tile_c).astype(jnp.uint8)
    return jnp.mod(cells[..., 0], grid), jnp.mod(cells[..., 1], grid), tag


def update(cfg: MemoryConfig, mem: MemoryState, obs) -> MemoryState:
    """The memory after sensing ``obs`` (f32[11]) at the agent's cell (one agent; vmap it over agents)."""
    offset, ray, step, kind = (jnp.asarray(a) for a in update_table(cfg.radius))
    here = offset_from_obs(obs)
    n = ray_steps(obs)[ray]  # i32[E]
    orthogonal = jnp.asarray(~IS_DIAGONAL)[ray]
    claim = jnp.where(step <= n, FREE, UNKNOWN)
    claim = jnp.where((kind == _RAY) & orthogonal & (step == n + 1), BLOCKED, claim)
    claim = jnp.where(kind == _SELF, FREE, claim).astype(jnp.uint8)
    rows, cols, tag = _slot_and_tag(cfg, here + offset)
    stale = mem.tag[rows, cols] != tag  # the slot describes another tile: forget it
    cell = mem.cell.at[rows, cols].set(jnp.where(stale, jnp.uint8(UNKNOWN), mem.cell[rows, cols]))
    visits = mem.visits.at[rows, cols].set(jnp.where(stale, jnp.uint8(0), mem.visits[rows, cols]))
    cell = cell.at[rows, cols].max(claim)
    own = (rows[0], cols[0])
    visits = visits.at[own].set(jnp.minimum(visits[own].astype(jnp.int32) + 1, VISIT_SAT).astype(jnp.uint8))
    return MemoryState(cell, visits, mem.tag.at[rows, cols].set(tag))


def crop_offsets(crop: int) -> np.ndarray:
    """i32[K * K, 2]: the crop's cells relative to the agent, row-major from (-K//2, -K//2)."""
    half = crop // 2
    r, c = np.meshgrid(np.arange(-half, half + 1), np.arange(-half, half + 1), indexing="ij")
    return np.stack([r.ravel(), c.ravel()], axis=1).astype(np.int32)


def read_crop(cfg: MemoryConfig, mem: MemoryState, obs):
    """f32[3 K^2]: known-free, known-blocked and scaled visits of the K x K cells around the agent (and with
    ``goal_channel`` a fourth K^2: 1 on the goal cell)."""
    cells = offset_from_obs(obs) + jnp.asarray(crop_offsets(cfg.crop))
    rows, cols, tag = _slot_and_tag(cfg, cells)
    valid = mem.tag[rows, cols] == tag
    state = jnp.where(valid, mem.cell[rows, cols], jnp.uint8(UNKNOWN))
    visits = jnp.where(valid, mem.visits[rows, cols], jnp.uint8(0)).astype(jnp.float32)
    free = (state == FREE).astype(jnp.float32)
    blocked = (state == BLOCKED).astype(jnp.float32)
    seen = jnp.minimum(visits, jnp.float32(cfg.visit_cap)) / jnp.float32(cfg.visit_cap)
    parts = [free, blocked, seen]
    if cfg.goal_channel:
        parts.append(jnp.all(cells == 0, axis=-1).astype(jnp.float32))
    return jnp.concatenate(parts)


def step_features(cfg: MemoryConfig, mem: MemoryState, obs):
    """``(memory, features f32[3 K^2])``: update with ``obs`` (f32[11]), then read the crop."""
    mem = update(cfg, mem, obs)
    return mem, read_crop(cfg, mem, obs)


def sequence_features(cfg: MemoryConfig, obs, reset):
    """f32[B, T, 3 K^2]: the features along a batch of sequences (``obs`` f32[B, T, 11], ``reset`` bool[B, T],
    the memory emptied before each step where ``reset``); no gradient flows through them."""
    empty = empty_memory(cfg)

    def one(obs_seq, reset_seq):
        def body(mem, x):
            o, r = x
            mem = restart_where(r, empty, mem)
            return step_features(cfg, mem, o)

        return jax.lax.scan(body, empty, (obs_seq, reset_seq))[1]

    return jax.lax.stop_gradient(jax.vmap(one)(jnp.asarray(obs, jnp.float32), jnp.asarray(reset, bool)))

