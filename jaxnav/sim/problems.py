"""Problems on maps, on the host: the one set of (map, start, goal) problems that the front door, the evaluation and
DAgger share.

A :class:`Problems` names its maps (``map_names``, ``map_paths``: the scenario files), may hold the maps themselves
(``grids``), and holds one row per problem; :meth:`Problems.batch_on` is its one conversion to the device form
(:class:`jaxnav.sim.bank.ScenarioBatch`, maps as indices into a map bank; :attr:`Problems.batch` on its own bank
when it holds its maps). ``jaxnav.problems(...)`` (the library's problems on a NumPy map or from
scenario files), the test problems of :mod:`jaxnav.evaluation.problems` (one family, sampled from scenario files)
and the rounds' problems of :mod:`jaxnav.training.dagger` (drawn from the training maps) are all of this class.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from jaxnav.errors import InputError, JaxnavError
from jaxnav.maps.mapio import GridMap
from jaxnav.sim.bank import MapBank, ScenarioBatch, batch_of, build_bank


@dataclasses.dataclass(frozen=True, eq=False)
class Problems:
    """N problems on a few maps, as arrays; ``map_index`` points into ``map_paths`` / ``map_names``.

    ``start``, ``goal``: i32[N, 2] (row, col); ``optimal``: f64[N] (from the scenario file); ``line``: i32[N]
    (1-based line in its scenario file); ``map_index``: i32[N]; ``astar_steps``: i32[N], the moves of each
    problem's A* path (a step budget's base), or None until it is known; ``grids``: the maps themselves, in
    map-index order, or None (the evaluation reads them from ``map_paths`` through its map cache).
    """

    family: str  # what the problems are: a test family ("maze-2", "random-30", ...) or "train" (DAgger)
    map_paths: tuple[str, ...]  # the scenario files, in map-index order ("" where a map has none)
    map_names: tuple[str, ...]
    map_index: np.ndarray  # i32[N]
    start: np.ndarray  # i32[N, 2]
    goal: np.ndarray  # i32[N, 2]
    optimal: np.ndarray  # f64[N]
    line: np.ndarray  # i32[N]
    astar_steps: np.ndarray | None = None  # i32[N]
    grids: tuple[GridMap, ...] | None = None  # the maps, in map-index order (None: read from map_paths)

    def __len__(self) -> int:
        return int(self.map_index.shape[0])

    def __repr__(self) -> str:
        """One line: how many problems of which family on which map(s), never the cells."""
        n = len(self)
        if self.grids is not None:
            maps = ", ".join(f"{g.name!r} {g.height}x{g.width}" for g in self.grids[:3])
        else:
            maps = ", ".join(repr(name) for name in self.map_names[:3])
        more = f" and {len(self.map_names) - 3} more" if len(self.map_names) > 3 else ""
        return (f"Problems({n} problems of {self.family!r} on {maps}{more}; start/goal [{n}, 2], "
                f"optimal/astar_steps [{n}])")

    def with_grids(self, grids) -> Problems:
        """The same problems holding their maps ``grids`` (one :class:`~jaxnav.maps.mapio.GridMap` per map name,
        checked by name)."""
        grids = tuple(grids)
        if tuple(g.name for g in grids) != tuple(self.map_names):
            raise InputError(f"problems of {self.family!r}: maps {[g.name for g in grids]} given for "
                             f"{list(self.map_names)}")
        return dataclasses.replace(self, grids=grids)

    def _own_grids(self) -> tuple[GridMap, ...]:
        if self.grids is None:
            raise InputError(f"problems of {self.family!r} hold no maps (Problems.with_grids)")
        return self.grids

    @functools.cached_property
    def bank(self) -> MapBank:
        """The :class:`~jaxnav.sim.bank.MapBank` of the problems' own maps (built once; needs ``grids``)."""
        return build_bank(list(self._own_grids()))

    @functools.cached_property
    def batch(self) -> ScenarioBatch:
        """The :class:`~jaxnav.sim.bank.ScenarioBatch` of the problems on :attr:`bank` (built once)."""
        return self.batch_on(self.bank)

    def batch_on(self, bank: MapBank) -> ScenarioBatch:
        """The :class:`~jaxnav.sim.bank.ScenarioBatch` of the problems on ``bank`` (their maps, by name, must be in
        it; ``astar_steps`` must be known): the one conversion of the host problems to the device form."""
        if self.astar_steps is None:
            raise JaxnavError(f"problems of {self.family!r} have no A* step counts (Problems.with_astar_steps)")
        return batch_of(bank, self.map_names, self.map_index, self.start, self.goal, self.optimal, self.astar_steps)

    def budgets(self, protocol="strict") -> np.ndarray:
        """i32[N]: each problem's step budget under ``protocol`` ("strict", "paper" or a
        :class:`~jaxnav.sim.rules.Protocol`)."""
        from jaxnav.sim.gymnax_env import protocol_of
        from jaxnav.sim.rules import step_budget

        if self.astar_steps is None:
            raise JaxnavError(f"problems of {self.family!r} have no A* step counts (Problems.with_astar_steps)")
        return step_budget(protocol_of(protocol), self.astar_steps, xp=np)

    def keys(self) -> list[tuple[str, int]]:
        """``(map name, line)`` of every problem: what identifies a problem across runs."""
        return [(self.map_names[m], int(ln)) for m, ln in zip(self.map_index, self.line)]

    def take(self, index) -> Problems:
        """The problems at ``index`` (int array or bool mask), same maps."""
        return dataclasses.replace(
            self, map_index=self.map_index[index], start=self.start[index], goal=self.goal[index],
            optimal=self.optimal[index], line=self.line[index],
            astar_steps=None if self.astar_steps is None else self.astar_steps[index],
        )

    def with_astar_steps(self, astar_steps) -> Problems:
        """The same problems with their A* step counts ``astar_steps`` (i32[N])."""
        steps = np.asarray(astar_steps, np.int32)
        if steps.shape != (len(self),):
            raise JaxnavError(f"astar_steps has shape {steps.shape}, expected ({len(self)},)")
        return dataclasses.replace(self, astar_steps=steps)
