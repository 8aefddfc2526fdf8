"""Problems on maps, on the host: the one batch of (map, start, goal) problems that evaluation and DAgger share.

A :class:`Problems` names its maps (``map_names``, ``map_paths``: the scenario files) and holds one row per
problem; :func:`jaxnav.sim.bank.problem_batch` is its one conversion to the device form
(:class:`jaxnav.sim.bank.ScenarioBatch`, maps as indices into a map bank). The test problems of
:mod:`jaxnav.evaluation.problems` (one family, sampled from scenario files) and the rounds' problems of
:mod:`jaxnav.training.dagger` (drawn from the training maps) are both of this class.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxnav.errors import JaxnavError


@dataclasses.dataclass(frozen=True, eq=False)
class Problems:
    """N problems on a few maps, as arrays; ``map_index`` points into ``map_paths`` / ``map_names``.

    ``start``, ``goal``: i32[N, 2] (row, col); ``optimal``: f64[N] (from the scenario file); ``line``: i32[N]
    (1-based line in its scenario file); ``map_index``: i32[N]; ``astar_steps``: i32[N], the moves of each
    problem's A* path (a step budget's base), or None until it is known.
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

    def __len__(self) -> int:
        return int(self.map_index.shape[0])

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
