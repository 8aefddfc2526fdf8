"""The results report, all its Markdown and JSON: the paper's own numbers, the tables of Tables IV-VI,
the protocol pieces, the curves' table, and ``results.md`` / ``results.json``.

Everything here is plain Python on the host: it turns :class:`~jaxnav.reporting.stats.AgentStats` (and an
evaluation's results, duck-typed) into text. Nothing here runs an agent.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from jaxnav.fileio import atomic_write_text
from jaxnav.moves import MOVE_NAMES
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


# ---------------------------------------------------------------------------- an evaluation's report
# (duck-typed: the objects are jaxnav.evaluation.experiments' ProtocolSpec, FamilyResult, EvalSettings, Evaluation)


def tables_markdown(spec, results: Sequence, settings) -> str:
    """The Tables IV-VI of one protocol, one per family, the paper's numbers beside ours."""

    parts = [f"### Protocol `{spec.name}`", ""]
    for res in results:
        rows = [("astar" if spec.average_over == "all" else "", res.stats["astar"], "A* (all problems)")]
        if spec.average_over == "solved":
            for name, st in res.astar_on_solved.items():
                rows.append(("astar" if name == "lstm" else "", st, f"A* (on the problems {agent_label(name)} solved)"))
        for name, st in res.stats.items():
            if name != "astar":
                rows.append((name if name == "lstm" else "", st, None))
        n_maps = len(res.problems.map_names)
        where = (f"{len(res.problems)} problems: up to {settings.paths_per_map} from each of {n_maps} maps "
                 f"({', '.join(res.problems.map_names)}); {spec.sampling.describe()}; seed {settings.seed}. "
                 f"{spec.describe()}.")
        parts += [family_table(res.family, rows, where), ""]
    return "\n".join(parts)


def pieces_markdown(rows: Sequence[dict], settings) -> str:
    """The protocol-piece section of ``results.md``."""

    caption = (
        "### What moves the numbers: the protocol pieces one at a time\n\n"
        f"Each variant changes one rule of `strict` towards `paper` (or of `paper` back); every row of a family "
        f"uses the same problems per sampling rule (up to {settings.piece_paths} pooled from the table maps, "
        f"seed {settings.seed}). Success over all problems."
    )

    lines = [ablation_table(rows, caption), "",
             "Success (%) by the goal's direction from the start (problems in brackets): the angle input wraps "
             "from +pi to -pi at W.", "",
             "| Family | Agent | Variant | " + " | ".join(MOVE_NAMES) + " |", "|---|---|---|" + "---|" * 8]
    for row in rows:
        if row["variant"] not in ("strict", "paper") or "directions" not in row:
            continue
        cells = [f"{100 * k / n:.0f} ({n})" if n else "-" for k, n in row["directions"]]
        lines.append(f"| {row['family']} | {row['agent']} | {row['variant']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def results_markdown(ev, settings, command: str, run_dir: Path) -> str:
    """The whole ``results.md``."""
    lines = [
        "# Online tests (Tables IV-VI)",
        "",
        f"Run `{run_dir}`; made by `{command}`.",
        "",
        "Agents: A* on the host (wall time per problem), every trained model of the run through the batched "
        "simulator, and the classic online planners (greedy, Bug2, LRTA*, D* Lite: they see what the LSTM sees, "
        "the eight ranges, the goal's direction and distance and their own past) on the host, Numba, threads "
        "across the cores. *Average nodes expanded* is A*'s expansions and, for an online agent, the steps it "
        "took. *Solved length*: length travelled over the agent's solved problems; its *ratio to A\\**: per "
        "problem, over A*'s length on the same problem. *Success @Nx*: the strict protocol again with N times "
        "the A* steps as the budget (never gets there vs too slow). *Time per step*: a model's time alone over "
        "its mean steps; a planner's time over its moves. *Memory per agent*: a model's recurrent state; a "
        "planner's knowledge map, h table and search buffers on the family's largest map. A planner's time "
        "*alone* is one problem on one thread (the others running beside it), *batched* the family's wall time "
        "over its problems. "
        "Time *alone*: one path rolled out by itself (a batch of 1, compiled apart, median of 3 runs, mean over "
        f"{settings.time_paths} problems); *batched*: amortized over one batch of at least {settings.timing_batch} "
        "paths. The 95% interval is Wilson's. The paper's columns repeat Tables IV-VI (50 paths, 5 from each of "
        "10 maps, length <= 300).",
        "",
    ]
    note = ev.left_out_note()
    if note:
        lines += [f"Note: {note[0].upper()}{note[1:]}; every figure below is over the other problems.", ""]
    for spec in ev.specs:
        lines += [tables_markdown(spec, ev.tables[spec.name], settings), ""]
    curve_files = {k: v for k, v in ev.files.items() if k.startswith("curves")}
    if ev.curves:
        lines += ["### Success rate against the maximum path length (Figures 8, 9)", ""]
        for spec in ev.specs:
            if spec.name not in ev.curves:
                continue
            lines.append(f"- `{spec.name}`: {spec.describe()}; up to {settings.curve_paths} problems per point "
                         f"({spec.sampling.with_max(max(settings.curve_lengths)).describe()}, nested per limit).")
            for role in (f"curves-{spec.name}-csv", f"curves-{spec.name}-png"):
                if role in curve_files:
                    lines.append(f"  - `{Path(curve_files[role]).name}`")
        lines.append("")
        lines += _curve_table(ev)
    if ev.pieces:
        lines += [pieces_markdown(ev.pieces, settings), ""]
    pictures = [v for k, v in ev.files.items() if k.startswith(("examples", "training"))]
    if pictures:
        lines += ["### Pictures", ""] + [f"- `{Path(p).relative_to(run_dir) if Path(p).is_relative_to(run_dir) else p}`"
                                          for p in pictures] + [""]
    return "\n".join(lines)


def _curve_table(ev) -> list[str]:
    """The curve points as a compact Markdown table (success % per limit, one row per agent)."""
    out = []
    for protocol, points in ev.curves.items():
        if not points:
            continue
        limits = sorted({p.max_length for p in points})
        out += [f"`{protocol}` success rate (%) by maximum optimal length:", "",
                "| Family | Agent | " + " | ".join(f"<= {x:g}" for x in limits) + " |",
                "|---|---|" + "---|" * len(limits)]
        for family in sorted({p.family for p in points}):
            for agent in dict.fromkeys(p.agent for p in points):
                row = {p.max_length: p for p in points if p.family == family and p.agent == agent}
                if row:
                    cells = [f"{100 * row[x].rate:.1f}" if x in row else "-" for x in limits]
                    out.append(f"| {family} | {agent} | " + " | ".join(cells) + " |")
        out.append("")
    return out


def results_payload(ev, settings, command: str, run_dir: Path) -> dict:
    """The whole ``results.json``: per protocol the ``--json`` shape plus full detail."""
    protocols = {}
    for spec in ev.specs:
        fams = {}
        for res in ev.tables[spec.name]:
            fams[res.family] = {
                "agents": {k: st.full_entry() for k, st in res.stats.items()},
                "astar_on_solved": {k: st.full_entry() for k, st in res.astar_on_solved.items()},
                "maps": list(res.problems.map_names),
                "problems": [[m, ln] for m, ln in res.problems.keys()],
            }
        protocols[spec.name] = {
            "protocol": spec.name,
            "description": spec.describe(),
            "sampling": dataclasses.asdict(spec.sampling),
            "simulator": dataclasses.asdict(spec.protocol),
            "astar": dataclasses.asdict(spec.astar),
            "average_over": spec.average_over,
            "families": fams,
        }
        if spec.name in ev.curves:
            protocols[spec.name]["curves"] = [
                {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                 for k, v in dataclasses.asdict(p).items()} | {"success_rate": p.rate} for p in ev.curves[spec.name]]
            protocols[spec.name]["curve_timings"] = ev.curve_timings[spec.name]
    pieces = [{"family": r["family"], "agent": r["agent"], "variant": r["variant"], "settings": r["settings"],
               "compile_s": r["compile_s"], "run_s": r["run_s"], "batch": r["batch"],
               "directions": r.get("directions"), **r["stats"].full_entry()}
              for r in ev.pieces]
    return {
        "command": command,
        "run": str(run_dir),
        "settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(settings).items()},
        "protocols": protocols,
        "pieces": pieces,
        "files": ev.files,
        "left_out_on_water": dict(ev.left_out),  # family -> problems not run (start or end on water)
        # family -> {"problems": not run (start or end on a blocked cell), "first": its file:line or None}
        "left_out_on_blocked": {f: {"problems": n, "first": first}
                                for f, (n, first) in ev.left_out_blocked.items()},
    }


def json_summary(ev) -> dict:
    """The ``--json`` line: one protocol's exact shape, or ``{"protocols": {NAME: that shape}}`` for both."""
    objs = {spec.name: json_line(spec.name, {r.family: r.stats for r in ev.tables[spec.name]}) for spec in ev.specs}
    if len(objs) == 1:
        return next(iter(objs.values()))
    return {"protocols": objs}
