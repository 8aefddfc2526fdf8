"""The pieces of the results report, Markdown and JSON: the paper's own numbers, a family's table of Tables
IV-VI, the protocol pieces' table, the ``--json`` line, writing ``results.md`` / ``results.json``.

Everything here is plain Python on the host: it turns :class:`~jaxnav.reporting.stats.AgentStats`, mappings and
plain values into text; it reads no object of a higher layer (the layer test checks every parameter's annotation).
The report of a whole evaluation, which reads the evaluation's objects, is :mod:`jaxnav.evaluation.report`.
Nothing here runs an agent.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from jaxnav.fileio import atomic_write_text
from jaxnav.reporting.stats import AgentStats

# The keys of one agent in the ``--json`` line, in this order (issue 5's schema).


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


def _bytes(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    for unit, size in (("MB", 1 << 20), ("kB", 1 << 10)):
        if x >= size:
            return f"{x / size:.1f} {unit}"
    return f"{int(x)} B"


def table_header(generous_factor: float = 10.0) -> str:
    """The header row of a results table (the generous budget's factor named in its column)."""
    generous = f"Success @{generous_factor:g}x" if math.isfinite(generous_factor) else "Success, generous budget"
    return (
        f"| Agent | Success Rate | 95% interval | {generous} | Average time (s), alone | Average time (s), batched "
        "| Time per step (s) | Average length | Solved length (mean / median) "
        "| Ratio to A* on solved (mean / median) | Average nodes expanded | Collisions | Timeouts | Paths "
        "| Averages over | Memory per agent | Paper: success | Paper: time (s) | Paper: length | Paper: expanded |"
    )


TABLE_HEADER = table_header()
TABLE_RULE = "|" + "---|" * 20


def table_row(stats: AgentStats, label: str | None = None, paper: PaperRow | None = None) -> str:
    """One Markdown row of a results table."""
    low, high = stats.interval
    cells = [
        label or agent_label(stats.agent),
        _pct(stats.success_rate),
        f"{_pct(low)} - {_pct(high)}",
        _pct(stats.generous_rate),
        _sec(stats.seconds_per_path),
        _sec(stats.seconds_per_path_batched),
        _sec(stats.seconds_per_step),
        _num(stats.mean_length),
        f"{_num(stats.solved_length_mean)} / {_num(stats.solved_length_median)}",
        f"{_num(stats.solved_ratio_mean, 3)} / {_num(stats.solved_ratio_median, 3)}",
        _num(stats.mean_expanded),
        str(stats.collisions),
        str(stats.timeouts),
        str(stats.paths),
        f"{stats.averaged_over} ({stats.averaged_paths})",
        _bytes(stats.memory_bytes),
    ]
    if paper is None:
        cells += ["", "", "", ""]
    else:
        cells += [_pct(paper.success_rate, 0), _sec(paper.seconds), _num(paper.mean_length),
                  _num(paper.mean_expanded, 3)]
    return "| " + " | ".join(cells) + " |"


def family_table(
    family: str,
    rows: Sequence[tuple[str, AgentStats, str | None]],
    settings: str,
) -> str:
    """A Markdown table for one family: ``rows`` of (paper agent key or '', stats, label)."""
    title = PAPER_TABLES.get(family, (None,))[0]
    head = f"#### {family}" + (f" (paper: {title})" if title else "")
    factor = next((st.generous_factor for _, st, _ in rows if math.isfinite(st.generous_factor)), math.nan)
    lines = [head, "", settings, "", table_header(factor), TABLE_RULE]
    for paper_key, stats, label in rows:
        lines.append(table_row(stats, label, paper_row(family, paper_key) if paper_key else None))
    return "\n".join(lines)


def pieces_table(rows: Sequence[Mapping], caption: str) -> str:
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
            f"| {_pct(low)} - {_pct(high)} | {stats.collisions} | {stats.timeouts} | {stats.paths} "
            f"| {row['settings']} |"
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
