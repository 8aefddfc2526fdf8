"""Many maps packed once on the device, and scenarios as arrays.

A :class:`MapBank` holds every distinct map of an evaluation in ONE flat array of cells:
map ``m`` occupies cells ``offset[m] .. offset[m] + height[m] * width[m]`` in row-major
order, so memory grows with the cells of the distinct maps, never with the number of
scenarios and never with ``maps x largest map``. One extra blocked *sentinel* cell sits at
the end (index ``total_cells``): every position outside its map gathers from it, so a
lookup never needs a second bounds branch.

Per cell the bank keeps what the simulator reads each step, precomputed once on the host:

- ``blocked``: bool[C + 1] (the sentinel is blocked);
- ``ranges``: f32[C + 1, 8], the eight proximity ranges of :func:`jaxnav.sim.sensing.range_maps`
  (the one definition; cell-major so that one agent's eight ranges are one contiguous row,
  which gathers faster than eight strided reads of an ``[8, C]`` layout);
- ``free_moves``: u8[C + 1], bit ``k`` set when the destination of move ``k`` lies inside
  the map and is free (the legal set when a protocol lets diagonals cut corners).

A :class:`ScenarioBatch` is the problems of an evaluation as arrays (map index, start,
goal, optimal length, A* step count); ``N`` scenarios over ``M`` maps cost ``O(N)`` ints,
never a copy of a map. :meth:`jaxnav.sim.problems.Problems.batch_on` makes one from the host's problems.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxnav.errors import JaxnavError
from jaxnav.maps.mapio import GridMap, Scenarios
from jaxnav.moves import NUM_MOVES, legal_moves_map, move_bits
from jaxnav.planning.optimal import step_counts
from jaxnav.sim.sensing import range_maps

_BITS = (1 << np.arange(NUM_MOVES)).astype(np.uint8)  # u8[8]


class MapBank(struct.PyTreeNode):
    """Maps packed flat; see the module docstring. ``C`` = total cells, ``M`` = maps."""

    blocked: jnp.ndarray  # bool[C + 1]
    ranges: jnp.ndarray  # f32[C + 1, 8]
    free_moves: jnp.ndarray  # u8[C + 1]
    offset: jnp.ndarray  # i32[M]: first cell of each map
    height: jnp.ndarray  # i32[M]
    width: jnp.ndarray  # i32[M]
    names: tuple[str, ...] = struct.field(pytree_node=False, default=())

    @property
    def num_maps(self) -> int:
        return int(self.offset.shape[0])

    @property
    def total_cells(self) -> int:
        """Cells of all maps, without the sentinel."""
        return int(self.blocked.shape[0]) - 1

    def index_of(self, name: str) -> int:
        """The map index of ``name``; JaxnavError if the bank has no such map."""
        try:
            return self.names.index(name)
        except ValueError:
            raise JaxnavError(f"map {name!r} is not in the bank") from None

    def nbytes(self) -> int:
        """Bytes held by the bank's arrays."""
        return int(sum(np.asarray(a).nbytes for a in (self.blocked, self.ranges, self.free_moves,
                                                      self.offset, self.height, self.width)))


def free_moves_map(blocked: np.ndarray) -> np.ndarray:
    """u8[H, W]: bit ``k`` set when move ``k``'s destination is inside and free (corners ignored; none from a
    blocked cell): :func:`jaxnav.moves.legal_moves_map` with corner cutting, as bits."""
    return move_bits(legal_moves_map(blocked, cut_corners=True) & ~np.asarray(blocked, bool)[None])


def build_bank(grids: Sequence[GridMap]) -> MapBank:
    """Pack ``grids`` (distinct names) into one :class:`MapBank`, computing each map's ranges once."""
    names = [g.name for g in grids]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise JaxnavError(f"map {dup!r} appears twice in the bank")
    if not grids:
        raise JaxnavError("a map bank needs at least one map")
    sizes = np.array([g.height * g.width for g in grids], dtype=np.int64)
    total = int(sizes.sum())
    if total + 1 >= 2**31:
        raise JaxnavError(f"{total} cells do not fit int32 indices")
    offset = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int32)
    blocked = np.ones(total + 1, dtype=bool)
    ranges = np.zeros((total + 1, NUM_MOVES), dtype=np.float32)
    free = np.zeros(total + 1, dtype=np.uint8)
    for g, start, size in zip(grids, offset, sizes):
        cells = slice(int(start), int(start + size))
        blocked[cells] = g.blocked.reshape(-1)
        ranges[cells] = range_maps(g.blocked).reshape(NUM_MOVES, -1).T
        free[cells] = free_moves_map(g.blocked).reshape(-1)
    return MapBank(
        blocked=jnp.asarray(blocked),
        ranges=jnp.asarray(ranges),
        free_moves=jnp.asarray(free),
        offset=jnp.asarray(offset),
        height=jnp.asarray(np.array([g.height for g in grids], np.int32)),
        width=jnp.asarray(np.array([g.width for g in grids], np.int32)),
        names=tuple(names),
    )


# ---------------------------------------------------------------------------- gathers (pure JAX)


def cell_index(bank: MapBank, map_index, pos):
    """i32[]: the flat cell of ``pos`` (i32[2], row, col) in map ``map_index``; the sentinel if outside."""
    row, col = pos[0], pos[1]
    height, width = bank.height[map_index], bank.width[map_index]
    inside = (row >= 0) & (row < height) & (col >= 0) & (col < width)
    flat = bank.offset[map_index] + row * width + col
    return jnp.where(inside, flat, bank.blocked.shape[0] - 1)


def ranges_at(bank: MapBank, map_index, pos):
    """f32[8]: the eight proximity ranges at ``pos`` (i32[2]) in map ``map_index`` (zeros outside)."""
    return bank.ranges[cell_index(bank, map_index, pos)]


def is_free(bank: MapBank, map_index, pos):
    """bool[]: whether ``pos`` (i32[2]) lies inside map ``map_index`` and is passable."""
    return ~bank.blocked[cell_index(bank, map_index, pos)]


def free_moves_at(bank: MapBank, map_index, pos):
    """bool[8]: whether each move's destination from ``pos`` is inside and free (corner cutting allowed)."""
    bits = bank.free_moves[cell_index(bank, map_index, pos)]
    return (bits & jnp.asarray(_BITS)) != 0


# ---------------------------------------------------------------------------- scenarios


class ScenarioBatch(struct.PyTreeNode):
    """``N`` problems as arrays; ``map_index`` points into a :class:`MapBank`."""

    map_index: jnp.ndarray  # i32[N]
    start: jnp.ndarray  # i32[N, 2] (row, col)
    goal: jnp.ndarray  # i32[N, 2] (row, col)
    optimal: jnp.ndarray  # f32[N]: the optimal octile length (from the scenario file)
    astar_steps: jnp.ndarray  # i32[N]: the number of moves of the A* path

    def __len__(self) -> int:
        return int(self.map_index.shape[0])

    def take(self, index) -> ScenarioBatch:
        """The scenarios at ``index`` (an int array or slice)."""
        return jax.tree_util.tree_map(lambda a: np.asarray(a)[index], self)


def astar_step_counts(grid: GridMap, scen: Scenarios) -> np.ndarray:
    """i32[N]: the number of moves of the A* path of each problem (no corner cutting); -1 if unreachable."""
    return step_counts([grid.blocked], np.zeros(len(scen), np.int32), scen.start, scen.goal)


def batch_of(bank: MapBank, names: Sequence[str], map_index, start, goal, optimal, astar_steps) -> ScenarioBatch:
    """The :class:`ScenarioBatch` of N problems on maps ``names[map_index[i]]`` (each must be in ``bank``).

    ``map_index`` i32[N] into ``names``; ``start``, ``goal`` i32[N, 2]; ``optimal`` f32[N]; ``astar_steps`` i32[N].
    """
    n = len(map_index)
    index = np.array([bank.index_of(name) for name in names], np.int32)
    return ScenarioBatch(
        map_index=index[np.asarray(map_index, np.int64)] if n else np.zeros(0, np.int32),
        start=np.asarray(start, np.int32).reshape(n, 2),
        goal=np.asarray(goal, np.int32).reshape(n, 2),
        optimal=np.asarray(optimal, np.float32).reshape(n),
        astar_steps=np.asarray(astar_steps, np.int32).reshape(n),
    )


def build_scenarios(bank: MapBank, pairs: Sequence[tuple[GridMap, Scenarios]],
                    astar_steps: Sequence[np.ndarray] | None = None) -> ScenarioBatch:
    """One :class:`ScenarioBatch` of all problems of ``pairs``, in order; each map must be in ``bank``.

    ``astar_steps``: optional i32[N_i] per pair (else computed with A* on the host).
    """
    steps = []
    for i, (grid, scen) in enumerate(pairs):
        m = bank.index_of(grid.name)
        if (int(bank.height[m]), int(bank.width[m])) != (grid.height, grid.width):
            raise JaxnavError(f"map {grid.name!r} has a different size in the bank")
        counts = astar_step_counts(grid, scen) if astar_steps is None else np.asarray(astar_steps[i], np.int32)
        if counts.shape != (len(scen),):
            raise JaxnavError(f"astar_steps for {grid.name!r} has shape {counts.shape}, expected ({len(scen)},)")
        steps.append(counts)
    if not steps:
        raise JaxnavError("no scenarios")
    sizes = [len(scen) for _, scen in pairs]
    return batch_of(bank, [grid.name for grid, _ in pairs], np.repeat(np.arange(len(pairs)), sizes),
                    np.concatenate([np.asarray(s.start).reshape(-1, 2) for _, s in pairs]),
                    np.concatenate([np.asarray(s.goal).reshape(-1, 2) for _, s in pairs]),
                    np.concatenate([np.asarray(s.optimal) for _, s in pairs]), np.concatenate(steps))


def pack(pairs: Sequence[tuple[GridMap, Scenarios]],
         astar_steps: Sequence[np.ndarray] | None = None) -> tuple[MapBank, ScenarioBatch]:
    """A bank of the distinct maps of ``pairs`` (first occurrence order) and the batch of all their problems."""
    grids: dict[str, GridMap] = {}
    for grid, _ in pairs:
        seen = grids.setdefault(grid.name, grid)
        if seen is not grid and seen.fingerprint() != grid.fingerprint():
            raise JaxnavError(f"two different maps are named {grid.name!r}")
    bank = build_bank(list(grids.values()))
    return bank, build_scenarios(bank, pairs, astar_steps)
