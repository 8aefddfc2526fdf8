"""The results report: per-agent statistics, the Wilson interval, the paper's own numbers,
the tables of Tables IV-VI as Markdown, and ``results.md`` / ``results.json``.

Everything here is plain Python and NumPy on the host: it turns per-problem outcome
arrays into :class:`AgentStats` and the stats into text. Nothing here runs an agent.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from jaxnav.fileio import atomic_write_text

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
        raise ValueError(f"need 0 <= successes <= trials, got {successes} of {trials}")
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


def summarize(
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
        seconds_per_path_batched=float(seconds_per_path if seconds_per_path_batched is None else seconds_per_path_batched),
        averaged_over=averaged_over,
        averaged_paths=k,
    )


# --------------------------------------------------------------------------------------
# The paper's own numbers (Tables IV-VI: 50 paths, 5 from each of 10 maps, length <= 300)

@dataclasses.dataclass(frozen=True)
class PaperRow:
    """One row of Tables IV-VI as printed in the paper."""

    success_rate: float
    seconds: float
    mean_length: float
    mean_expanded: float


PAPER_TABLES: dict[str, tuple[str, dict[str, PaperRow]]] = {
    "dao": ("Table IV (Dragon Age maps)", {
        "astar": PaperRow(1.00, 3.37e-4, 45.82, 47.029),
        "lstm": PaperRow(0.68, 1.69e-3, 53.39, 44.41),
    }),
    "maze-8": ("Table V (mazes, corridors 8 wide)", {
        "astar": PaperRow(1.00, 2.96e-4, 50.90, 53.69),
        "lstm": PaperRow(0.26, 1.98e-3, 61.71, 52.92),
    }),
    "random-25": ("Table VI (random maps, 25% blocked)", {
        "astar": PaperRow(1.00, 2.84e-4, 61.60, 49.85),
        "lstm": PaperRow(0.82, 2.04e-3, 71.57, 56.02),
    }),
}


def paper_row(family: str, agent: str) -> PaperRow | None:
    """The paper's row for ``agent`` (``astar`` or ``lstm``) on ``family``, if the paper has one."""
    table = PAPER_TABLES.get(family)
    return None if table is None else table[1].get(agent)


# --------------------------------------------------------------------------------------
# Markdown

def _pct(x: float | None, digits: int = 1) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:.{digits}f} %"


def _num(x: float | None, digits: int = 2) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _sec(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.2e}"


def agent_label(agent: str) -> str:
    """The table name of an agent key: ``astar`` -> ``A*``, ``lstm`` -> ``LSTM``."""
    return {"astar": "A*", "lstm": "LSTM", "mlp": "MLP"}.get(agent, agent)


TABLE_HEADER = (
    "| Agent | Success Rate | 95% interval | Average time (s), alone | Average time (s), batched "
    "| Average length | Average nodes expanded | Collisions | Timeouts | Paths | Averages over "
    "| Paper: success | Paper: time (s) | Paper: length | Paper: expanded |"
)
TABLE_RULE = "|" + "---|" * 15


def table_row(stats: AgentStats, label: str | None = None, paper: PaperRow | None = None) -> str:
    """One Markdown row of a results table."""
    low, high = stats.interval
    cells = [
        label or agent_label(stats.agent),
        _pct(stats.success_rate),
        f"{_pct(low)} - {_pct(high)}",
        _sec(stats.seconds_per_path),
        _sec(stats.seconds_per_path_batched),
        _num(stats.mean_length),
        _num(stats.mean_expanded),
        str(stats.collisions),
        str(stats.timeouts),
        str(stats.paths),
        f"{stats.averaged_over} ({stats.averaged_paths})",
    ]
    if paper is None:
        cells += ["", "", "", ""]
    else:
        cells += [_pct(paper.success_rate, 0), _sec(paper.seconds), _num(paper.mean_length), _num(paper.mean_expanded, 3)]
    return "| " + " | ".join(cells) + " |"


def family_table(
    family: str,
    rows: Sequence[tuple[str, AgentStats, str | None]],
    settings: str,
) -> str:
    """A Markdown table for one family: ``rows`` of (paper agent key or '', stats, label)."""
    title = PAPER_TABLES.get(family, (None,))[0]
    head = f"#### {family}" + (f" (paper: {title})" if title else "")
    lines = [head, "", settings, "", TABLE_HEADER, TABLE_RULE]
    for paper_key, stats, label in rows:
        lines.append(table_row(stats, label, paper_row(family, paper_key) if paper_key else None))
    return "\n".join(lines)


def ablation_table(rows: Sequence[Mapping], caption: str) -> str:
    """A Markdown table of protocol-piece effects: rows of {family, agent, variant, stats, settings}."""
    lines = [
        caption,
        "",
        "| Family | Agent | Variant | Success Rate | 95% interval | Collisions | Timeouts | Paths | Settings |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        stats: AgentStats = row["stats"]
        low, high = stats.interval
        lines.append(
            f"| {row['family']} | {agent_label(stats.agent)} | {row['variant']} | {_pct(stats.success_rate)} "
            f"| {_pct(low)} - {_pct(high)} | {stats.collisions} | {stats.timeouts} | {stats.paths} | {row['settings']} |"
        )
    return "\n".join(lines)


def json_line(protocol: str, families: Mapping[str, Mapping[str, AgentStats]]) -> dict:
    """The ``--json`` object of one protocol: ``{"protocol", "families": {F: {AGENT: {...}}}}``."""
    return {
        "protocol": protocol,
        "families": {
            fam: {agent: stats.json_entry() for agent, stats in agents.items()}
            for fam, agents in families.items()
        },
    }


def write_results(run_dir: str | Path, markdown: str, payload: Mapping) -> tuple[Path, Path]:
    """Write ``results.md`` and ``results.json`` into ``run_dir`` atomically; return their paths."""
    run_dir = Path(run_dir)
    md, js = run_dir / "results.md", run_dir / "results.json"
    atomic_write_text(md, markdown if markdown.endswith("\n") else markdown + "\n")
    atomic_write_text(js, json.dumps(payload, indent=2, sort_keys=False, allow_nan=False) + "\n")
    return md, js
