"""Per-agent statistics of per-problem outcomes: :class:`AgentStats` (a table row) and the Wilson interval."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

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
        )
        return out


def _finite(x: float) -> float | None:
    """``x`` as a float, or None (JSON null) when it is nan or infinite."""
    x = float(x)
    return x if math.isfinite(x) else None


def outcome_stats(
    agent: str,
    success,
    collision,
    timeout,
    length,
    expanded,
    seconds_per_path: float,
    seconds_per_path_batched: float | None = None,
    average_over=None,
    averaged_over: str = "all",
) -> AgentStats:
    """Per-problem outcomes (bool[N] success/collision/timeout, f64[N] length/expanded) to a row.

    ``average_over``: optional bool[N], the problems the means cover (default: all of them).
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
    )
