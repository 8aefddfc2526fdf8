"""Pictures: a map with the A* path and the agent's path over it, success-rate vs
maximum-path-length curves with their 95% intervals shaded, and the training curves of a run.

Matplotlib with the non-interactive Agg backend (no display needed); every function draws
one figure from plain arrays, writes a PNG atomically and returns its path.
"""

from __future__ import annotations

import dataclasses
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from jaxnav.errors import JaxnavError
from jaxnav.fileio import atomic_write_bytes

if TYPE_CHECKING:
    from matplotlib.axes import Axes

COLORS = {"astar": "#1f77b4", "lstm": "#d62728", "mlp": "#2ca02c"}
_CYCLE = ["#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f"]


def _wrap(text: str, width: int) -> str:
    """``text`` wrapped to lines of at most ``width`` characters (its own line breaks kept)."""
    import textwrap

    return "\n".join(textwrap.fill(line, max(width, 40)) for line in text.split("\n"))


def agent_color(agent: str, index: int = 0) -> str:
    """A fixed colour for the known agents, a cycled one for the others."""
    return COLORS.get(agent, _CYCLE[index % len(_CYCLE)])


def _subplots(rows: int, columns: int, figsize: tuple[float, float], **options: Any):
    """A new Figure (not pyplot's) and its ``axes`` array (always 2-D)."""
    layout = options.pop("layout", None)
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(rows, columns, squeeze=False, **options)


def save_figure(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Render ``fig`` to PNG bytes, write them atomically to ``path`` and close the figure."""
    buf = io.BytesIO()
    FigureCanvasAgg(fig)  # the figure gets an Agg canvas of its own: pyplot's (a notebook's) backend is untouched
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    path = Path(path)
    atomic_write_bytes(path, buf.getvalue())
    return path


# --------------------------------------------------------------------------------------
# Maps with paths

@dataclasses.dataclass(frozen=True)
class PathExample:
    """One problem to draw: the map, start and goal, the A* cells and the agent's cells.

    ``blocked``: bool[H, W]; ``start``, ``goal``: (row, col); ``astar_cells``,
    ``agent_cells``: i32[L, 2] (row, col) in visiting order.
    """

    title: str
    blocked: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]
    astar_cells: np.ndarray
    agent_cells: np.ndarray
    outcome: str  # "success", "collision" or "timeout"
    agent: str = "lstm"
    others: tuple = ()  # more agents on the same problem: (name, cells i32[L, 2], outcome) each


def _crop(example: PathExample, margin: int = 8) -> tuple[int, int, int, int]:
    """Row and column bounds ``(r0, r1, c0, c1)`` around both paths, at least 24 cells wide."""
    cells = [np.asarray(example.start)[None], np.asarray(example.goal)[None]]
    for arr in (example.astar_cells, example.agent_cells, *(cells for _, cells, _ in example.others)):
        arr = np.asarray(arr).reshape(-1, 2)
        if arr.size:
            cells.append(arr)
    pts = np.concatenate(cells)
    height, width = example.blocked.shape
    r0, c0 = pts.min(0) - margin
    r1, c1 = pts.max(0) + margin + 1
    span = max(r1 - r0, c1 - c0, 24)
    rc, cc = (r0 + r1) // 2, (c0 + c1) // 2
    r0, r1 = max(0, rc - span // 2), min(height, rc - span // 2 + span)
    c0, c1 = max(0, cc - span // 2), min(width, cc - span // 2 + span)
    return int(r0), int(r1), int(c0), int(c1)


def draw_example(ax: Axes, example: PathExample) -> None:
    """Draw one :class:`PathExample` on ``ax``: map (black = blocked), A* path, agent path."""
    r0, r1, c0, c1 = _crop(example)
    ax.imshow(example.blocked[r0:r1, c0:c1], cmap="gray_r", vmin=0, vmax=1.6, interpolation="nearest",
              extent=(c0 - 0.5, c1 - 0.5, r1 - 0.5, r0 - 0.5))
    astar = np.asarray(example.astar_cells).reshape(-1, 2)
    agent = np.asarray(example.agent_cells).reshape(-1, 2)
    if astar.size:
        ax.plot(astar[:, 1], astar[:, 0], "-", color=COLORS["astar"], lw=2.2, alpha=0.8, label="A*")
    if agent.size:
        color = agent_color(example.agent)
        ax.plot(agent[:, 1], agent[:, 0], "-", color=color, lw=1.4, label=example.agent.upper())
        if example.outcome != "success":
            ax.plot(agent[-1, 1], agent[-1, 0], "x", color=color, ms=10, mew=2.5, label=example.outcome)
    for k, (name, cells, outcome) in enumerate(example.others):
        cells = np.asarray(cells).reshape(-1, 2)
        if cells.size:
            color = agent_color(name, k)
            ax.plot(cells[:, 1], cells[:, 0], "--", color=color, lw=1.1, alpha=0.9, label=name)
            if outcome != "success":
                ax.plot(cells[-1, 1], cells[-1, 0], "x", color=color, ms=8, mew=2)
    ax.plot(example.start[1], example.start[0], "o", color="#2ca02c", ms=8, mec="k", label="start")
    ax.plot(example.goal[1], example.goal[0], "*", color="#ffbf00", ms=15, mec="k", label="goal")
    ax.set_xlim(c0 - 0.5, c1 - 0.5)
    ax.set_ylim(r1 - 0.5, r0 - 0.5)
    ax.set_title(example.title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])


def plot_examples(path: str | Path, examples: Sequence[PathExample], suptitle: str = "", columns: int = 3) -> Path:
    """A grid of map panels, one per example, with a shared legend; written as PNG."""
    if not examples:
        raise JaxnavError("no examples to draw")
    columns = max(1, min(columns, len(examples)))
    rows = math.ceil(len(examples) / columns)
    fig, axes = _subplots(rows, columns, figsize=(4.2 * columns, 4.6 * rows + 0.8),
                             layout="constrained")
    for ax in axes.flat[len(examples):]:
        ax.axis("off")
    for ax, example in zip(axes.flat, examples):
        draw_example(ax, example)
    handles = {}
    for ax in axes.flat[: len(examples)]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles.keys()), loc="outside lower center", ncol=len(handles),
               frameon=False)
    if suptitle:
        fig.suptitle(_wrap(suptitle, 36 * columns), fontsize=10)
    return save_figure(fig, path)


# --------------------------------------------------------------------------------------
# Success rate against the maximum path length (Figures 8, 9)

@dataclasses.dataclass(frozen=True)
class CurvePoint:
    """One point of a success curve: ``successes`` of ``paths`` problems with optimal length <= ``max_length``."""

    family: str
    agent: str
    max_length: float
    paths: int
    successes: int
    low: float
    high: float
    solved_ratio_mean: float = float("nan")  # length over the optimal length, on the solved problems
    solved_ratio_median: float = float("nan")

    @property
    def rate(self) -> float:
        return self.successes / self.paths if self.paths else float("nan")


CURVE_COLUMNS = ("protocol", "family", "agent", "max_length", "paths", "successes", "success_rate", "success_low",
                 "success_high", "solved_length_ratio_mean", "solved_length_ratio_median")


def _csv_num(x: float) -> str:
    return f"{x:.6f}" if math.isfinite(x) else ""


def curves_csv(points: Sequence[CurvePoint], protocol: str) -> str:
    """The curve points as CSV text (header :data:`CURVE_COLUMNS`)."""
    lines = [",".join(CURVE_COLUMNS)]
    for p in points:
        lines.append(f"{protocol},{p.family},{p.agent},{p.max_length:g},{p.paths},{p.successes},"
                     f"{p.rate:.6f},{p.low:.6f},{p.high:.6f},{_csv_num(p.solved_ratio_mean)},"
                     f"{_csv_num(p.solved_ratio_median)}")
    return "\n".join(lines) + "\n"


def plot_success_curves(path: str | Path, points: Sequence[CurvePoint], title: str, subtitle: str = "") -> Path:
    """Success rate vs maximum path length, one panel per family, one line per agent, 95% band shaded."""
    if not points:
        raise JaxnavError("no curve points to draw")
    families = sorted({p.family for p in points})
    agents = list(dict.fromkeys(p.agent for p in points))
    columns = min(3, len(families))
    rows = math.ceil(len(families) / columns)
    fig, axes = _subplots(rows, columns, figsize=(5.0 * columns, 3.8 * rows + 0.8))
    for ax in axes.flat[len(families):]:
        ax.axis("off")
    for ax, family in zip(axes.flat, families):
        for i, agent in enumerate(agents):
            pts = sorted((p for p in points if p.family == family and p.agent == agent), key=lambda p: p.max_length)
            if not pts:
                continue
            x = np.array([p.max_length for p in pts])
            color = agent_color(agent, i)
            ax.fill_between(x, [100 * p.low for p in pts], [100 * p.high for p in pts], color=color, alpha=0.2, lw=0)
            ax.plot(x, [100 * p.rate for p in pts], "o-", color=color, ms=3.5, label=agent.upper())
        n = [p.paths for p in points if p.family == family]
        ax.set_title(f"{family}  ({min(n)}-{max(n)} problems per point)", fontsize=10)
        ax.set_xlabel("maximum optimal path length")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("success rate (%), 95% Wilson band")
    axes[0][0].legend(loc="best", fontsize=9)
    fig.suptitle(title + (f"\n{_wrap(subtitle, 40 * columns)}" if subtitle else ""), fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


# --------------------------------------------------------------------------------------
# Training curves


_X_KEYS = ("step", "epoch", "iteration", "update")
_SERIES_KEYS = ("model", "agent", "name")


_SKIP = ("time", "seconds", "wall_s", "wall_seconds", "elapsed", "lr", "learning_rate")


def _numeric(rec: Mapping):
    """The (key, value) pairs of ``rec`` that are finite numbers worth drawing."""
    for key, value in rec.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or key in _SKIP:
            continue
        if math.isfinite(value):
            yield key, float(value)


def plot_training_curves(path: str | Path, records: Sequence[Mapping], title: str = "training") -> Path:
    """Every numeric metric of ``records`` against the epoch (or step): losses in one panel,
    accuracies in another, anything else in a third; one line per model and metric.

    A record is one ``metrics.jsonl`` line: per-model metrics under ``"models": {NAME: {...}}``
    (``jaxnav.training.trainer``'s layout), or flat keys with an optional ``"model"`` name.
    """
    if not records:
        raise JaxnavError("no training metrics to draw")
    xkey = next((k for k in _X_KEYS if any(k in r for r in records)), None)
    skey = next((k for k in _SERIES_KEYS if any(isinstance(r.get(k), str) for r in records)), None)
    series: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for i, rec in enumerate(records):
        x = float(rec.get(xkey, i)) if xkey else float(i)
        nested = rec.get("models")
        if isinstance(nested, Mapping) and nested:
            for owner, sub in nested.items():
                if isinstance(sub, Mapping):
                    for key, value in _numeric(sub):
                        series.setdefault((str(owner), key), []).append((x, value))
            continue
        owner = str(rec.get(skey, "")) if skey else ""
        for key, value in _numeric(rec):
            if key != xkey:
                series.setdefault((owner, key), []).append((x, value))
    if not series:
        raise JaxnavError("no numeric training metrics to draw")

    def panel_of(key: str) -> str:
        return "loss" if "loss" in key else "accuracy" if "acc" in key else "other"

    panels = [p for p in ("loss", "accuracy", "other") if any(panel_of(k) == p for _, k in series)]
    fig, axes = _subplots(1, len(panels), figsize=(5.0 * len(panels), 3.8))
    owners = list(dict.fromkeys(o for o, _ in series))
    for ax, panel in zip(axes[0], panels):
        for (owner, key), pts in sorted(series.items()):
            if panel_of(key) != panel:
                continue
            pts.sort()
            xs, ys = zip(*pts)
            color = agent_color(owner, owners.index(owner)) if owner else None
            style = "--" if key.startswith(("val", "valid")) or "val" in key.split("_") else "-"
            label = f"{owner} {key}".strip()
            ax.plot(xs, ys, style, color=color, lw=1.3, marker="o" if len(xs) < 30 else None, ms=3, label=label)
        ax.set_xlabel(xkey or "record")
        ax.set_title(panel, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_walks(blocked: np.ndarray, starts: np.ndarray, goals: np.ndarray, walks: Sequence, ax: Axes | None = None,
               path: str | Path | None = None):
    """The whole map ``blocked`` (bool[H, W]) with every start (``starts`` i32[N, 2], green) and goal (star) and each
    agent's walks (``walks``: ``(name, cells per problem i32[L_i, 2], success bool[N])``; a failed walk ends in an
    x). Returns the figure; ``path`` also writes it as a PNG."""
    if ax is None:
        height, width = np.shape(blocked)
        scale = 6.0 / max(height, width)
        fig, axes = _subplots(1, 1, (max(3.0, width * scale), max(3.0, height * scale)))
        ax = axes[0, 0]
    else:
        fig = ax.figure
    ax.imshow(np.asarray(blocked), cmap="gray_r", vmin=0, vmax=1.6, interpolation="nearest")
    for k, (name, cells, success) in enumerate(walks):
        color = agent_color(name, k)
        for i, walk in enumerate(cells):
            walk = np.asarray(walk).reshape(-1, 2)
            ax.plot(walk[:, 1], walk[:, 0], "-", color=color, lw=1.4, alpha=0.9, label=name if i == 0 else None)
            if not bool(np.asarray(success)[i]):
                ax.plot(walk[-1, 1], walk[-1, 0], "x", color=color, ms=9, mew=2.2)
    starts, goals = np.asarray(starts).reshape(-1, 2), np.asarray(goals).reshape(-1, 2)
    ax.plot(starts[:, 1], starts[:, 0], "o", color="#2ca02c", ms=7, mec="k", ls="none", label="start")
    ax.plot(goals[:, 1], goals[:, 0], "*", color="#ffbf00", ms=13, mec="k", ls="none", label="goal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.01), ncol=4, fontsize=7, frameon=False)
    if path is not None:
        save_figure(fig, path)
    return fig
