"""The one record of what happened on each of N problems: :class:`Outcome` (NumPy, on the host).

Every producer gives it: the device rollout (:func:`jaxnav.sim.rollout.rollout`), the host planners
(:func:`jaxnav.planning.online.run_planner`, :func:`~jaxnav.planning.online.run_problems`), A* and the agents in the
evaluation (:mod:`jaxnav.evaluation.solvers`, with its timing and memory figures) and the front door
(:func:`jaxnav.rollout`, re-exported as ``jaxnav.Outcome``). Every consumer reads it: the evaluation's tables
(:func:`jaxnav.reporting.stats.outcome_stats`), its pictures, :func:`jaxnav.plot_paths`.

``success``, ``collision`` and ``timeout`` partition the problems: exactly one is true for each. A planner that
stops early, knowing it cannot reach the goal, counts as a timeout and is also marked in ``gave_up``.

The walks (``cells``) are one padded array, i32[N, T + 1, 2]: row i is problem i's start, then the cell after each
of its ``steps[i]`` steps, then its last cell repeated up to the common length; :meth:`Outcome.walk` gives the
walk alone (i32[steps_i + 1, 2]). A row of -1 was not recorded (the evaluation records a planner's walks only on
the problems it draws, and A* has no walk where it found no path): its walk is None.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import ClassVar

import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class Outcome:
    """What happened on each of N problems (NumPy host arrays; see the module doc)."""

    agent: str
    success: np.ndarray  # bool[N]: reached the goal within the budget
    collision: np.ndarray  # bool[N]: hit a blocked cell
    timeout: np.ndarray  # bool[N]: neither (the budget ran out, or a planner gave up)
    steps: np.ndarray  # i32[N]: steps taken (including a final collision)
    length: np.ndarray  # f32[N] (device) or f64[N] (host): octile length travelled (A*: the path found)
    cells: np.ndarray | None = None  # i32[N, T + 1, 2]: the walks, padded (module doc); None: not recorded
    optimal: np.ndarray | None = None  # f64[N]: A*'s length (the front door's: the problems' own)
    effort: np.ndarray | None = None  # f64[N]: the work per problem (A*: nodes expanded); default: the steps
    gave_up: np.ndarray | None = None  # bool[N]: a planner stopped early (counted in timeout); default: none
    seconds: np.ndarray | None = None  # f64[N]: wall time of each problem (host planners; NaN where not timed)
    trial_lengths: np.ndarray | None = None  # f64[N, trials]: LRTA*'s length of each trial (NaN = failed)
    # the evaluation's figures of the agent on these problems
    seconds_alone: float = math.nan  # per path, run alone
    seconds_batched: float = math.nan  # per path, amortized over a big batch
    seconds_per_step: float = math.nan  # compute time per move (online agents)
    memory_bytes: float = math.nan  # what one agent holds while solving one problem
    generous: np.ndarray | None = None  # bool[N]: success under the generous budget (strict protocol only)
    generous_factor: float = math.nan

    PER_PROBLEM: ClassVar[tuple[str, ...]] = ("success", "collision", "timeout", "steps", "length", "cells",
                                              "optimal", "effort", "gave_up", "seconds", "trial_lengths",
                                              "generous")

    def __post_init__(self):
        if self.effort is None:
            object.__setattr__(self, "effort", np.asarray(self.steps, np.float64))
        if self.gave_up is None:
            object.__setattr__(self, "gave_up", np.zeros(np.shape(self.success), bool))

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.success))

    def take(self, index) -> Outcome:
        """The outcome on the problems ``index`` (a slice, indices or a bool mask), figures kept."""
        rows = {k: np.asarray(getattr(self, k))[index] for k in self.PER_PROBLEM if getattr(self, k) is not None}
        return dataclasses.replace(self, **rows)

    def walk(self, i: int) -> np.ndarray | None:
        """i32[steps_i + 1, 2]: problem ``i``'s start and the cell after each step; None when not recorded."""
        if self.cells is None or self.cells[i, 0, 0] < 0:
            return None
        return self.cells[i, : int(self.steps[i]) + 1]

    def walks(self) -> tuple[np.ndarray | None, ...]:
        """Every problem's :meth:`walk`."""
        return tuple(self.walk(i) for i in range(len(self.success)))

    def __repr__(self) -> str:
        """One line: the counts, the success rate, the mean steps, the arrays' shapes (never the walks' cells)."""
        n = len(self.success)
        if n == 0:
            return f"Outcome(agent={self.agent!r}, 0 problems)"
        arrays = "success/collision/timeout/steps/length" + ("/optimal" if self.optimal is not None else "")
        walks = ""
        if self.cells is not None:
            walked = sum(len(w) for w in self.walks() if w is not None)
            walks = f", cells {n} walks of [L_i, 2] ({walked} cells)"
        return (f"Outcome(agent={self.agent!r}, {n} problems: {int(np.sum(self.success))} success, "
                f"{int(np.sum(self.collision))} collision, {int(np.sum(self.timeout))} timeout; success rate "
                f"{self.success_rate:.3f}, mean steps {float(np.mean(self.steps)):.1f}; arrays {arrays} [{n}]{walks})")


def pad_walks(walks: Sequence[np.ndarray | None]) -> np.ndarray:
    """i32[N, T + 1, 2]: the walks (each i32[L_i, 2], or None / empty: not recorded, a row of -1) as
    :attr:`Outcome.cells`, each last cell repeated up to the longest."""
    longest = max((len(w) for w in walks if w is not None), default=1)
    out = np.full((len(walks), max(longest, 1), 2), -1, np.int32)
    for i, w in enumerate(walks):
        if w is not None and len(w):
            out[i, : len(w)] = w
            out[i, len(w):] = w[-1]
    return out


__all__ = ["Outcome", "pad_walks"]
