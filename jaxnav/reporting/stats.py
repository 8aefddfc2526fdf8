"""Per-agent statistics of per-problem outcomes: :class:`AgentStats` (a table row) and the Wilson interval."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import ArrayLike

from jaxnav.errors import InputError

Z95 = 1.959963984540054  # the two-sided 95% normal quantile


# The keys of one agent in the ``--json`` line, in this order (issue 5's schema).
JSON_AGENT_KEYS = (
    "success_rate",
    "success_low",
    "success_high",
    "mean_length",
    "mean_expanded",
    "seconds_per_path",
    "collisions",
    "timeouts",
    "paths",
)


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval ``(low, high)`` of a success proportion; ``(0, 1)`` for no trials."""
    if trials < 0 or successes < 0 or successes > trials:
        raise InputError(f"need 0 <= successes <= trials, got {successes} of {trials}")
    if trials == 0:
        return 0.0, 1.0
    n = float(trials)
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    center = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    # Exact ends at 0 and n (the closed forms give them up to rounding).
    low = 0.0 if successes == 0 else max(0.0, center - half)
    high = 1.0 if successes == trials else min(1.0, center + half)
    return low, high


@dataclasses.dataclass(frozen=True)
class AgentStats:
    """One agent's results on one family's problems under one protocol (a table row)."""

    agent: str
    paths: int
    successes: int
    collisions: int
    timeouts: int
    mean_length: float  # path length travelled, averaged as ``averaged_over`` says
    mean_expanded: float  # A*: nodes expanded; online agent: steps taken
    seconds_per_path: float  # one path run alone (A*: wall time per problem)
    seconds_per_path_batched: float  # amortized over the whole batch (A*: same as alone)
    averaged_over: str  # "all" or "solved" (the problems the averages cover)
    averaged_paths: int  # how many problems the averages cover
    solved_length_mean: float = math.nan  # length travelled over the solved problems (mean, median)
    solved_length_median: float = math.nan
    solved_ratio_mean: float = math.nan  # that length over A*'s on the same problems, per problem (mean, median)
    solved_ratio_median: float = math.nan
    generous_successes: int = -1  # successes under the generous budget (-1: not measured)
    generous_factor: float = math.nan  # the generous budget, times the A* steps
    seconds_per_step: float = math.nan  # compute time per move (online agents)
    memory_bytes: float = math.nan  # what one agent holds while solving one problem

    @property
    def generous_rate(self) -> float:
        return self.generous_successes / self.paths if self.paths and self.generous_successes >= 0 else math.nan

    @property
    def success_rate(self) -> float:
        return self.successes / self.paths if self.paths else float("nan")

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.paths)

    def json_entry(self) -> dict:
        """The issue-5 JSON object of this row (exactly :data:`JSON_AGENT_KEYS`)."""
        low, high = self.interval
        return {
            "success_rate": _finite(self.success_rate),
            "success_low": low,
            "success_high": high,
            "mean_length": _finite(self.mean_length),
            "mean_expanded": _finite(self.mean_expanded),
            "seconds_per_path": _finite(self.seconds_per_path),
            "collisions": int(self.collisions),
            "timeouts": int(self.timeouts),
            "paths": int(self.paths),
        }

    def full_entry(self) -> dict:
        """The JSON entry plus the batched time and what the averages cover (``results.json``)."""
        out = self.json_entry()
        out.update(
            successes=int(self.successes),
            seconds_per_path_batched=_finite(self.seconds_per_path_batched),
            averaged_over=self.averaged_over,
            averaged_paths=int(self.averaged_paths),
            solved_length_mean=_finite(self.solved_length_mean),
            solved_length_median=_finite(self.solved_length_median),
            solved_length_ratio_mean=_finite(self.solved_ratio_mean),
            solved_length_ratio_median=_finite(self.solved_ratio_median),
            generous_factor=_finite(self.generous_factor),
            generous_successes=None if self.generous_successes < 0 else int(self.generous_successes),
            generous_success_rate=_finite(self.generous_rate),
            seconds_per_step=_finite(self.seconds_per_step),
            memory_bytes=_finite(self.memory_bytes),
        )
        return out


def _finite(x: float) -> float | None:
    """``x`` as a float, or None (JSON null) when it is nan or infinite."""
    x = float(x)
    return x if math.isfinite(x) else None


def solved_length_stats(success: ArrayLike, length: ArrayLike,
                        reference: ArrayLike | None) -> tuple[float, float, float, float]:
    """``(mean, median)`` of the length travelled over the solved problems and ``(mean, median)`` of its ratio
    to ``reference`` (A*'s length, f64[N]) on the same problems; problems with no finite positive reference are
    left out of the ratio. NaN where nothing is solved."""
    success = np.asarray(success, bool)
    length = np.asarray(length, np.float64)
    solved = length[success]
    nan = math.nan
    mean_len = float(solved.mean()) if solved.size else nan
    median_len = float(np.median(solved)) if solved.size else nan
    if reference is None:
        return mean_len, median_len, nan, nan
    reference = np.asarray(reference, np.float64)
    ok = success & np.isfinite(reference) & (reference > 0)
    ratio = length[ok] / reference[ok]
    return mean_len, median_len, (float(ratio.mean()) if ratio.size else nan), \
        (float(np.median(ratio)) if ratio.size else nan)


def outcome_stats(
    agent: str,
    success: ArrayLike,
    collision: ArrayLike,
    timeout: ArrayLike,
    length: ArrayLike,
    expanded: ArrayLike,
    seconds_per_path: float,
    seconds_per_path_batched: float | None = None,
    average_over: ArrayLike | None = None,
    averaged_over: str = "all",
    *,
    reference_length: ArrayLike | None = None,
    generous: ArrayLike | None = None,
    generous_factor: float = math.nan,
    seconds_per_step: float = math.nan,
    memory_bytes: float = math.nan,
) -> AgentStats:
    """Per-problem outcomes (bool[N] success/collision/timeout, f64[N] length/expanded) to a row.

    ``average_over``: optional bool[N], the problems the means cover (default: all of them);
    ``reference_length``: f64[N], A*'s lengths (for the solved-length ratio); ``generous``: bool[N], the
    successes under a ``generous_factor`` budget.
    """
    success = np.asarray(success, bool)
    n = int(success.shape[0])
    mask = np.ones(n, bool) if average_over is None else np.asarray(average_over, bool)
    length = np.asarray(length, np.float64)
    expanded = np.asarray(expanded, np.float64)
    k = int(mask.sum())
    mean_length = float(length[mask].mean()) if k else float("nan")
    mean_expanded = float(expanded[mask].mean()) if k else float("nan")
    return AgentStats(
        agent=agent,
        paths=n,
        successes=int(success.sum()),
        collisions=int(np.asarray(collision, bool).sum()),
        timeouts=int(np.asarray(timeout, bool).sum()),
        mean_length=mean_length,
        mean_expanded=mean_expanded,
        seconds_per_path=float(seconds_per_path),
        seconds_per_path_batched=float(seconds_per_path if seconds_per_path_batched is None
                                       else seconds_per_path_batched),
        averaged_over=averaged_over,
        averaged_paths=k,
        **dict(zip(("solved_length_mean", "solved_length_median", "solved_ratio_mean", "solved_ratio_median"),
                   solved_length_stats(success, length, reference_length))),
        generous_successes=-1 if generous is None else int(np.asarray(generous, bool).sum()),
        generous_factor=float(generous_factor) if generous is not None else math.nan,
        seconds_per_step=float(seconds_per_step),
        memory_bytes=float(memory_bytes),
    )
