"""The report of one evaluation: ``results.md``, ``results.json`` and the ``--json`` line, from the evaluation's
own objects (:class:`~jaxnav.evaluation.experiments.Evaluation`, :class:`~jaxnav.evaluation.experiments.ProtocolSpec`,
:class:`~jaxnav.evaluation.experiments.FamilyResult`, :class:`~jaxnav.evaluation.experiments.EvalSettings`), built
from the layer below's pieces (:mod:`jaxnav.reporting.tables`: a family's table, the protocol pieces' table, the JSON
line).
Plain Python on the host; nothing here runs an agent."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from jaxnav.moves import MOVE_NAMES
from jaxnav.reporting.tables import agent_label, family_table, json_line, pieces_table

if TYPE_CHECKING:
    from jaxnav.evaluation.experiments import EvalSettings, Evaluation, FamilyResult, ProtocolSpec


def tables_markdown(spec: ProtocolSpec, results: Sequence[FamilyResult], settings: EvalSettings) -> str:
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


def pieces_markdown(rows: Sequence[dict], settings: EvalSettings) -> str:
    """The protocol-piece section of ``results.md``."""

    caption = (
        "### What moves the numbers: the protocol pieces one at a time\n\n"
        f"Each variant changes one rule of `strict` towards `paper` (or of `paper` back); every row of a family "
        f"uses the same problems per sampling rule (up to {settings.piece_paths} pooled from the table maps, "
        f"seed {settings.seed}). Success over all problems."
    )

    lines = [pieces_table(rows, caption), "",
             "Success (%) by the goal's direction from the start (problems in brackets): the angle input wraps "
             "from +pi to -pi at W.", "",
             "| Family | Agent | Variant | " + " | ".join(MOVE_NAMES) + " |", "|---|---|---|" + "---|" * 8]
    for row in rows:
        if row["variant"] not in ("strict", "paper") or "directions" not in row:
            continue
        cells = [f"{100 * k / n:.0f} ({n})" if n else "-" for k, n in row["directions"]]
        lines.append(f"| {row['family']} | {row['agent']} | {row['variant']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def results_markdown(ev: Evaluation, settings: EvalSettings, command: str, run_dir: Path) -> str:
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
        f"{settings.time_paths} problems); *batched*: amortized over at least {settings.timing_batch} paths streamed "
        "through the simulator's slots (a finished agent's slot takes the next path). The 95% interval is "
        "Wilson's. The paper's columns repeat Tables IV-VI (50 paths, 5 from each of "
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


def _curve_table(ev: Evaluation) -> list[str]:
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


def results_payload(ev: Evaluation, settings: EvalSettings, command: str, run_dir: Path) -> dict:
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


def json_summary(ev: Evaluation) -> dict:
    """The ``--json`` line: one protocol's exact shape, or ``{"protocols": {NAME: that shape}}`` for both."""
    objs = {spec.name: json_line(spec.name, {r.family: r.stats for r in ev.tables[spec.name]}) for spec in ev.specs}
    if len(objs) == 1:
        return next(iter(objs.values()))
    return {"protocols": objs}


__all__ = ["json_summary", "pieces_markdown", "results_markdown", "results_payload", "tables_markdown"]
