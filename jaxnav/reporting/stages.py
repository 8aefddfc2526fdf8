"""What each stage of an agent adds: one table from several evaluation runs on the same problems.

An ablation of training stages (issue 26: the teacher alone, + the network, + PPO, ...) is measured by one
``python -m jaxnav.evaluate`` run per trained seed, every run with the same problem settings; this module reads
their ``results.json`` files and puts each stage's success beside the others and beside the planners
(D* Lite, greedy), per protocol view and family, as the mean over seeds and its range (lowest-highest).

A view is one figure of a protocol: ``strict`` (success at the budget the evaluation ran, 2x the A* steps),
``strict-10x`` (the same walks at the generous budget, ``--generous-factor``), ``paper`` (the authors' rules) and
``paper-collisions`` (how many problems ended in a collision under them). The runs must hold the same problems,
problem for problem (the families' ``problems`` lists of ``results.json``): anything else is a one-line error naming
the file, since a mean over other problems would be a silently wrong answer.

Plain Python on the host: it reads JSON files and writes text; it runs no agent.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from jaxnav.errors import JaxnavError
from jaxnav.fileio import atomic_write_text

# view name -> (protocol in results.json, the entry's key, a percentage?)
VIEWS: dict[str, tuple[str, str, bool]] = {
    "strict": ("strict", "success_rate", True),
    "strict-10x": ("strict", "generous_success_rate", True),
    "paper": ("paper", "success_rate", True),
    "paper-collisions": ("paper", "collisions", False),
}
VIEW_TITLES = {"strict": "strict, 2x the A* steps", "strict-10x": "strict, 10x the A* steps",
               "paper": "paper's rules", "paper-collisions": "collisions, paper's rules"}


@dataclasses.dataclass(frozen=True)
class Stage:
    """One row of the table: ``agent`` (its name in ``results.json``) of every run in ``runs`` (one a seed)."""

    label: str
    agent: str
    runs: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class Cell:
    """One stage's figure on one family in one view: every seed's value, their mean and range."""

    values: tuple[float, ...]

    @property
    def mean(self) -> float:
        return sum(self.values) / len(self.values)

    @property
    def low(self) -> float:
        return min(self.values)

    @property
    def high(self) -> float:
        return max(self.values)

    def text(self, percent: bool) -> str:
        """``75.1 (74.6-75.8)``: the mean over seeds (lowest-highest); ``75.0`` for one value or seeds that all
        agree. Percentages to one decimal; counts whole (a mean of counts to one decimal)."""
        def fmt(x: float, mean: bool = False) -> str:
            return f"{100 * x:.1f}" if percent else (f"{x:.1f}" if mean else f"{x:.0f}")
        if self.low == self.high:
            return fmt(self.values[0])
        return f"{fmt(self.mean, mean=True)} ({fmt(self.low)}-{fmt(self.high)})"


@dataclasses.dataclass(frozen=True)
class Row:
    """One row of the table: a stage (or a planner beside) and its cells, view -> family -> Cell (None: the runs
    hold no such figure, e.g. no generous budget)."""

    label: str
    agent: str
    seeds: int
    cells: dict[str, dict[str, Cell | None]]


@dataclasses.dataclass(frozen=True)
class Ablation:
    """The table: a row a stage, then the planners beside."""

    families: tuple[str, ...]
    views: tuple[str, ...]
    rows: tuple[Row, ...]
    problems: dict[str, int]  # family -> problems (the same in every run)
    runs: tuple[str, ...]

    def markdown(self) -> str:
        """The Markdown table: a row per stage, a column per view, each cell the families' figures joined by /."""
        fams = " / ".join(self.families)
        head = "| stage | agent | seeds | " + " | ".join(f"{VIEW_TITLES[v]}: {fams}" for v in self.views) + " |"
        lines = [head, "|---|---|---:|" + "---|" * len(self.views)]
        for row in self.rows:
            texts = []
            for view in self.views:
                percent = VIEWS[view][2]
                texts.append(" / ".join("-" if row.cells[view][f] is None else row.cells[view][f].text(percent)
                                        for f in self.families))
            lines.append(f"| {row.label} | `{row.agent}` | {row.seeds} | " + " | ".join(texts) + " |")
        counts = ", ".join(f"{f} {n}" for f, n in self.problems.items())
        lines += ["", f"Problems a family: {counts}; the same problems in every run. A cell: the mean over seeds "
                      "(lowest-highest) in %, collisions in problems."]
        return "\n".join(lines)

    def payload(self) -> dict:
        """The JSON form: every seed's value beside the means."""
        rows = []
        for row in self.rows:
            rows.append({"label": row.label, "agent": row.agent, "seeds": row.seeds, "views": {
                view: {f: None if c is None else {"values": list(c.values), "mean": c.mean, "low": c.low,
                                                  "high": c.high}
                       for f, c in fams.items()} for view, fams in row.cells.items()}})
        return {"families": list(self.families), "views": list(self.views), "problems": self.problems,
                "runs": list(self.runs), "rows": rows}


def read_results(run: str | Path) -> dict:
    """The ``results.json`` of run folder ``run`` (or that file itself); a one-line error when missing or damaged."""
    path = Path(run)
    if not path.exists():
        raise JaxnavError(f"{path}: no such run folder or results.json")
    path = path / "results.json" if path.is_dir() else path
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise JaxnavError(f"{path}: not found (evaluate the run first: python -m jaxnav.evaluate --run RUN)") from None
    except ValueError as err:
        raise JaxnavError(f"{path}: unreadable JSON: {err}") from None


def _problem_sets(results: Mapping, where: str) -> dict[tuple[str, str], list]:
    """(protocol, family) -> its problems list, for every protocol and family of one results.json."""
    try:
        return {(p, f): fam["problems"] for p, proto in results["protocols"].items()
                for f, fam in proto["families"].items()}
    except (KeyError, TypeError, AttributeError):
        raise JaxnavError(f"{where}: not a results.json of python -m jaxnav.evaluate (no protocols/families)") \
            from None


def _rules(results: Mapping) -> dict:
    """What must agree between runs besides the problems: each protocol's rules and sampling, the generous budget."""
    return {"protocols": {p: {k: proto.get(k) for k in ("simulator", "sampling", "astar")}
                          for p, proto in results["protocols"].items()},
            "generous_factor": results.get("settings", {}).get("generous_factor")}


def _value(entry: Mapping, key: str, where: str) -> float | None:
    value = entry.get(key)
    if value is None:
        return None
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise JaxnavError(f"{where}: {key} = {value!r} is not a number")
    return float(value)


def ablation_table(stages: Sequence[Stage], beside: Sequence[str] = ("dstar-lite", "greedy"),
             views: Sequence[str] = tuple(VIEWS), families: Sequence[str] | None = None,
             results: Mapping[str, Mapping] | None = None) -> Ablation:
    """The table of ``stages`` with the planners ``beside`` (each taken from the first run that holds it: every
    run has the same problems, checked), over ``views`` and ``families`` (default: those of the first run).
    ``results`` maps a run to its already-read ``results.json`` (default: read from disk)."""
    if not stages:
        raise JaxnavError("no stage to tabulate")
    for view in views:
        if view not in VIEWS:
            raise JaxnavError(f"view {view!r}: not one of {', '.join(VIEWS)}")
    runs: list[str] = []
    for stage in stages:
        if not stage.runs:
            raise JaxnavError(f"stage {stage.label!r}: no run folder")
        runs += [r for r in stage.runs if r not in runs]
    loaded = {r: (results[r] if results is not None and r in results else read_results(r)) for r in runs}
    first = runs[0]
    reference = _problem_sets(loaded[first], first)
    for run in runs[1:]:
        other = _problem_sets(loaded[run], run)
        for key, problems in reference.items():
            if key not in other:
                raise JaxnavError(f"{run}: no {key[0]} protocol on family {key[1]} (the first run {first} has it)")
            if other[key] != problems:
                raise JaxnavError(f"{run}: other problems than {first} on {key[1]} ({key[0]}): evaluate both with "
                                  f"the same --families/--split/--paths-per-map/--maps-per-family/--seed")
        if _rules(loaded[run]) != _rules(loaded[first]):
            raise JaxnavError(f"{run}: evaluated under other rules than {first} (a protocol's settings or "
                              f"--generous-factor differ)")
    fams = tuple(families) if families is not None else tuple(dict.fromkeys(f for _, f in reference))
    for view in views:
        proto = VIEWS[view][0]
        for f in fams:
            if (proto, f) not in reference:
                raise JaxnavError(f"{first}: no {proto} protocol on family {f!r} (evaluate with --protocol both)")

    def cells(agent: str, stage_runs: Sequence[str], label: str) -> dict[str, dict[str, Cell | None]]:
        out: dict[str, dict[str, Cell | None]] = {}
        for view in views:
            proto, key, _ = VIEWS[view]
            out[view] = {}
            for f in fams:
                values = []
                for run in stage_runs:
                    entries = loaded[run]["protocols"][proto]["families"][f]["agents"]
                    if agent not in entries:
                        raise JaxnavError(f"{run}: no agent {agent!r} on {f} ({proto}) for {label!r}; it has "
                                          f"{', '.join(entries)}")
                    values.append(_value(entries[agent], key, f"{run}: {agent} on {f} ({proto})"))
                out[view][f] = None if any(v is None for v in values) else Cell(tuple(values))
        return out

    rows = [Row(s.label, s.agent, len(s.runs), cells(s.agent, s.runs, s.label)) for s in stages]
    for name in beside:
        holder = next((r for r in runs if all(name in loaded[r]["protocols"][VIEWS[v][0]]["families"][f]["agents"]
                                              for v in views for f in fams)), None)
        if holder is None:
            raise JaxnavError(f"{name!r}: in no run of the table (evaluate one of them with --agents ...,{name})")
        rows.append(Row(name, name, 1, cells(name, [holder], name)))
    problems = {f: len(reference[(VIEWS[views[0]][0], f)]) for f in fams}
    return Ablation(fams, tuple(views), tuple(rows), problems, tuple(runs))


def parse_stage(text: str) -> Stage:
    """``LABEL=AGENT@RUN[,RUN...]`` (the ``--stage`` flag) as a Stage; a one-line error names a malformed one."""
    label, eq, rest = text.partition("=")
    agent, at, runs = rest.rpartition("@") if "@" in rest else ("", "", "")
    if not eq or not at or not label.strip() or not agent.strip() or not runs.strip():
        raise JaxnavError(f"--stage {text!r}: expected LABEL=AGENT@RUN[,RUN...] (e.g. '+ network=planner11@runs/s0,"
                          f"runs/s1')")
    return Stage(label.strip(), agent.strip(), tuple(r.strip() for r in runs.split(",") if r.strip()))


def write_ablation(table: Ablation, out: str | Path) -> tuple[Path, Path]:
    """Write ``out`` (Markdown) and the same name with ``.json``, atomically; return both paths."""
    md = Path(out)
    js = md.with_suffix(".json")
    atomic_write_text(md, table.markdown() + "\n")
    atomic_write_text(js, json.dumps(table.payload(), indent=2, allow_nan=False) + "\n")
    return md, js


__all__ = ["VIEWS", "Ablation", "Cell", "Row", "Stage", "ablation_table", "parse_stage", "read_results",
           "write_ablation"]
