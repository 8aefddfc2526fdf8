"""The paper's Table I datasets: A* paths on maze-4/maze-2/random-25/random-40 maps as one
stream of steps, cached on disk (:func:`build_datasets`).

How paths are drawn, what a step and its label (``LABELS``: wastar, field, astar) are, and the cache key:
``docs/dataset.md``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from jaxnav.data import cache as cache_mod
from jaxnav.errors import ConfigError, JaxnavError
from jaxnav.maps.mapio import GridMap, Scenarios, find_scenario_files, land_only, load_pair
from jaxnav.maps.mixture import SPLITS_FILE  # noqa: F401  (re-exported: the folder rule lives with the writer)
from jaxnav.moves import NUM_MOVES, STEP_COST
from jaxnav.progress import progress_bar

LABELS = ("field", "astar", "wastar")  # the label sources (config data.label, --label-source)
TEACHER_WEIGHT = {"field": 1.0, "astar": 1.0, "wastar": 25.0}  # heuristic weight of the A* that draws each path
TRAIN_STEPS, VAL_STEPS, MAX_PATH_LENGTH = 102_400, 10_240, 300.0  # Table I
PREV_ACTION_RULE = "goal-direction"  # sensing.initial_prev_action at each path's first step
# The split plan of Table I over Moving AI categories: (kind, parameter) per map slot.
SPLIT_PLAN = {
    "train": (("maze", 4), ("maze", 4), ("maze", 2), ("random", 25), ("random", 40)),
    "val": (("maze", 4), ("maze", 2), ("random", 25)),
}
_NAME = re.compile(r"^(maze|random|rooms|caves|open)\d+-(\d+)-\d+$")  # the generated kinds (maps.generators.MAP_KINDS)


@dataclasses.dataclass(frozen=True, eq=False)
class StepStream:
    """Whole paths as one stream of ``N`` steps (``P`` paths over ``M`` maps)."""

    obs: np.ndarray  # f32[N, 11]: sensing.observe at each step
    action: np.ndarray  # i32[N]: the label, a move index 0..7
    path_start: np.ndarray  # bool[N]: True at each path's first step
    pos: np.ndarray  # i32[N, 2]: the agent's cell (row, col)
    goal: np.ndarray  # i32[N, 2]: the path's goal (row, col)
    map_index: np.ndarray  # i32[N]: index into map_names
    map_names: tuple[str, ...]  # M names
    label_source: str  # "wastar", "field" or "astar"
    range_cap: float | None = None  # the cap applied to the ranges in obs, if any
    last_path_cut: bool = False  # whether the final path was cut to make exactly N steps

    def __len__(self) -> int:
        return int(self.action.shape[0])

    @property
    def num_paths(self) -> int:
        """P, the number of paths."""
        return int(self.path_start.sum())

    def path_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(begin, end)``: i64[P] each, path ``p`` is steps ``begin[p] .. end[p] - 1``."""
        begin = np.flatnonzero(self.path_start)
        return begin, np.append(begin[1:], len(self)).astype(np.int64)

    def label_counts(self) -> np.ndarray:
        """i64[8]: how often each move is the label."""
        return np.bincount(self.action, minlength=NUM_MOVES)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The stream as plain arrays (for the cache)."""
        return {
            "obs": self.obs, "action": self.action, "path_start": self.path_start, "pos": self.pos,
            "goal": self.goal, "map_index": self.map_index, "map_names": np.array(self.map_names, dtype=str),
            "label_source": np.array(self.label_source),
            "range_cap": np.array(np.nan if self.range_cap is None else float(self.range_cap)),
            "last_path_cut": np.array(bool(self.last_path_cut)),
        }

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> StepStream:
        """The inverse of :meth:`to_arrays`."""
        cap = float(a["range_cap"])
        return cls(obs=a["obs"], action=a["action"], path_start=a["path_start"], pos=a["pos"],
                   goal=a["goal"], map_index=a["map_index"], map_names=tuple(str(n) for n in a["map_names"]),
                   label_source=str(a["label_source"]), range_cap=None if math.isnan(cap) else cap,
                   last_path_cut=bool(a["last_path_cut"]))


class Datasets(NamedTuple):
    """Both splits and how they were obtained."""

    train: StepStream
    val: StepStream
    info: dict  # per split: maps, cache "hit"/"miss", seconds, cache file


# ---------------------------------------------------------------------------- choosing maps


def map_category(name: str) -> tuple[str, int] | None:
    """``maze512-4-0`` -> ("maze", 4); ``random512-40-3`` -> ("random", 40); else None."""
    m = _NAME.match(name)
    return (m.group(1), int(m.group(2))) if m else None


def pick_split_maps(folder: str | Path) -> dict[str, list[Path]]:
    """The scenario files of each split from a Moving AI folder (searched recursively).

    Each slot of :data:`SPLIT_PLAN` takes the next unused map of its category in name
    order (e.g. train: maze512-4-0, maze512-4-1, maze512-2-0, random512-25-0,
    random512-40-0). A folder without those categories gives its first 5 files (by name)
    to training and the next 3 to validation. A folder with a :data:`SPLITS_FILE` (a
    generated mixture, :mod:`jaxnav.maps.mixture`) uses the maps it names instead.
    """
    if (Path(folder) / SPLITS_FILE).is_file():
        return _listed_splits(Path(folder))
    files = find_scenario_files(folder)
    by_cat: dict[tuple[str, int], list[Path]] = {}
    for f in sorted(files, key=lambda p: _natural(p.name)):
        cat = map_category(f.name[: -len(".map.scen")])
        if cat is not None:
            by_cat.setdefault(cat, []).append(f)
    taken = {cat: 0 for cat in by_cat}
    out: dict[str, list[Path]] = {}
    for split, plan in SPLIT_PLAN.items():
        out[split] = []
        for cat in plan:
            if taken.get(cat, 0) >= len(by_cat.get(cat, [])):
                break
            out[split].append(by_cat[cat][taken[cat]])
            taken[cat] += 1
    if all(len(out[s]) == len(p) for s, p in SPLIT_PLAN.items()):
        return out
    need = sum(len(p) for p in SPLIT_PLAN.values())
    if len(files) < need:
        raise JaxnavError(f"{folder}: needs {need} scenario files (5 training + 3 validation maps), "
                          f"found {len(files)}")
    ordered = sorted(files, key=lambda p: _natural(p.name))
    n_train = len(SPLIT_PLAN["train"])
    return {"train": ordered[:n_train], "val": ordered[n_train:need]}


def _listed_splits(folder: Path) -> dict[str, list[Path]]:
    """The train/val scenario files named by ``folder/splits.json``; JaxnavError naming the file."""
    path = folder / SPLITS_FILE
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError) as err:
        raise JaxnavError(f"{path}: unreadable split file: {err}") from None
    out = {}
    for split in SPLIT_PLAN:
        names = doc.get(split) if isinstance(doc, dict) else None
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise JaxnavError(f"{path}: {split!r} must be a non-empty list of map names")
        out[split] = [folder / f"{name}.map.scen" for name in names]
        missing = [p.name for p in out[split] if not p.is_file()]
        if missing:
            raise JaxnavError(f"{path}: names missing scenario files: {', '.join(missing)}")
    return out


def _natural(text: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


# ---------------------------------------------------------------------------- building one split


def scen_hash(scen: Scenarios) -> str:
    """A hash of a scenario set's problems (starts, goals, listed lengths)."""
    h = hashlib.sha256()
    for a in (scen.start, scen.goal, scen.optimal):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def draw_order(scens: Sequence[Scenarios], max_path_length: float, rng: np.random.Generator) -> list[tuple[int, int]]:
    """``(map, problem)`` pairs in drawing order: each map's eligible problems shuffled, maps in turn."""
    queues = []
    for scen in scens:
        ok = np.flatnonzero((scen.optimal > 0) & (scen.optimal <= max_path_length))
        queues.append(rng.permutation(ok).tolist())
    order = []
    for depth in range(max((len(q) for q in queues), default=0)):
        order.extend((m, q[depth]) for m, q in enumerate(queues) if depth < len(q))
    return order


def _check_length(scen: Scenarios, j: int, actions: np.ndarray, what: str) -> None:
    from jaxnav.planning.optimal import listed_tolerance

    length = float(STEP_COST[actions].sum())
    listed = float(scen.optimal[j])
    precision = None if scen.precision is None else scen.precision[j:j + 1]
    if not abs(length - listed) <= float(listed_tolerance([listed], precision)[0]):
        raise JaxnavError(f"{scen.path or scen.map_name}:{int(scen.lines[j])}: listed optimal length "
                          f"{listed:.8g} but the {what} path has length {length:.8g}")


def solve_paths(pairs: Sequence[tuple[GridMap, Scenarios]], order: Sequence[tuple[int, int]], steps: int,
                label: str, progress: bool = False) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
    """``(map, problem, cells i32[L+1, 2], actions i32[L])`` of the first paths of ``order``
    that together have at least ``steps`` moves (all of them if they have fewer)."""
    from jaxnav.planning.optimal import distance_field, field_path, solve_each

    bar = progress_bar(desc="A* paths", total=steps, unit="step", enabled=progress, leave=False)
    maps = [grid.blocked for grid, _ in pairs]
    index = np.array([m for m, _ in order], np.int64)
    starts = [pairs[m][1].start[j] for m, j in order]
    goals = [pairs[m][1].goal[j] for m, j in order]
    optimal = solve_each(maps, index, starts, goals)
    weight = TEACHER_WEIGHT[label]  # a weighted A* path is valid but need not be optimal
    teacher = solve_each(maps, index, starts, goals, weight=weight) if weight != 1.0 else None
    chosen: list[tuple[int, int, np.ndarray, np.ndarray]] = []
    total = 0
    for m, j in order:
        if total >= steps:
            break
        scen = pairs[m][1]
        res, _ = next(optimal)
        if not math.isfinite(res.length):
            raise JaxnavError(f"{scen.path or scen.map_name}:{int(scen.lines[j])}: goal unreachable from start")
        _check_length(scen, j, res.actions, "A*")  # the listing is checked whatever the teacher
        if teacher is not None:
            res, _ = next(teacher)
        chosen.append((m, j, res.cells, res.actions))
        total += len(res.actions)
        if bar is not None:
            bar.update(min(len(res.actions), steps - (total - len(res.actions))))
    if bar is not None:
        bar.close()
    if label != "field":
        return chosen
    # "field": one distance field per distinct (map, goal), relabel each path along it
    groups: dict[tuple[int, int, int], list[int]] = {}
    for i, (m, j, _, _) in enumerate(chosen):
        gr, gc = (int(v) for v in pairs[m][1].goal[j])
        groups.setdefault((m, gr, gc), []).append(i)
    bar = progress_bar(desc="distance fields", total=len(groups), unit="field", enabled=progress, leave=False)
    for (m, gr, gc), members in groups.items():
        grid, scen = pairs[m]
        field = distance_field(grid.blocked, (gr, gc))
        for i in members:
            _, j, cells_a, actions_a = chosen[i]
            cells, actions = field_path(grid.blocked, field, scen.start[j], (gr, gc))
            if len(actions) != len(actions_a):  # optimal paths share their move counts
                raise AssertionError(f"field path of {len(actions)} moves, A* path of {len(actions_a)}")
            _check_length(scen, j, actions, "distance-field")
            chosen[i] = (m, j, cells, actions)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return chosen


def observe_steps(ranges: np.ndarray, pos: np.ndarray, goal: np.ndarray, prev: np.ndarray,
                  range_cap: float | None = None) -> np.ndarray:
    """f32[N, 11]: :func:`jaxnav.sim.sensing.observe` over N steps with one ``jax.jit(jax.vmap)``.

    ``ranges`` f32[N, 8], ``pos`` and ``goal`` i32[N, 2], ``prev`` i32[N].
    """
    import functools

    import jax

    from jaxnav.sim.sensing import observe

    fn = jax.jit(jax.vmap(functools.partial(observe, range_cap=range_cap)))
    return np.asarray(fn(ranges, pos, goal, prev), dtype=np.float32)


def assemble(pairs: Sequence[tuple[GridMap, Scenarios]], paths, steps: int, label: str,
             range_cap: float | None = None) -> StepStream:
    """The stream of ``paths`` (from :func:`solve_paths`), cut to exactly ``steps`` steps."""
    from jaxnav.sim.sensing import initial_prev_action, range_maps

    if not paths:
        raise JaxnavError("no paths to build a dataset from")
    cells = np.concatenate([p[2][:-1] for p in paths]).astype(np.int32)  # each path without its goal cell
    action = np.concatenate([p[3] for p in paths]).astype(np.int32)
    lengths = np.array([len(p[3]) for p in paths])
    if action.size < steps:
        raise JaxnavError(f"these maps give only {action.size} steps of paths with the given length limit; "
                          f"{steps} were asked for")
    begin = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    path_start = np.zeros(action.size, bool)
    path_start[begin] = True
    map_index = np.repeat([p[0] for p in paths], lengths).astype(np.int32)
    goal = np.repeat(np.array([pairs[p[0]][1].goal[p[1]] for p in paths], np.int32).reshape(-1, 2), lengths, axis=0)
    prev = np.empty(action.size, np.int32)
    prev[1:] = action[:-1]
    prev[path_start] = initial_prev_action(cells[path_start], goal[path_start])
    cut = action.size > steps
    cells, action, path_start, map_index, goal, prev = (
        a[:steps] for a in (cells, action, path_start, map_index, goal, prev))
    ranges = np.empty((steps, NUM_MOVES), np.float32)
    for m in np.unique(map_index).tolist():
        sel = map_index == m
        rmap = range_maps(pairs[m][0].blocked)  # f32[8, H, W]
        ranges[sel] = rmap[:, cells[sel, 0], cells[sel, 1]].T
    obs = observe_steps(ranges, cells, goal, prev, range_cap)
    return StepStream(obs=obs, action=action, path_start=path_start, pos=cells, goal=goal, map_index=map_index,
                      map_names=tuple(g.name for g, _ in pairs), label_source=label, range_cap=range_cap,
                      last_path_cut=bool(cut))


def build_stream(pairs: Sequence[tuple[GridMap, Scenarios]], steps: int, max_path_length: float, label: str,
                 rng: np.random.Generator, range_cap: float | None = None, progress: bool = False) -> StepStream:
    """One split: paths drawn from ``pairs`` (:func:`draw_order`), labelled, as ``steps`` steps."""
    if label not in LABELS:
        raise ConfigError(f"label source {label!r}: choose from {', '.join(LABELS)}")
    order = draw_order([s for _, s in pairs], max_path_length, rng)
    paths = solve_paths(pairs, order, steps, label, progress)
    return assemble(pairs, paths, steps, label, range_cap)


def split_key(pairs: Sequence[tuple[GridMap, Scenarios]], split: str, steps: int, max_path_length: float,
              seed: int, label: str, range_cap: float | None) -> dict:
    """Every setting that changes a split's stream: the cache key parts."""
    return {
        "split": split,
        "maps": [[g.name, g.fingerprint(), scen_hash(s)] for g, s in pairs],
        "steps": int(steps),
        "max_path_length": float(max_path_length),
        "seed": int(seed),
        "label": label,
        "range_cap": None if range_cap is None else float(range_cap),
        "prev_action": PREV_ACTION_RULE,
        "cut_corners": False,
    }


def _split_seed(seed: int, split: str) -> np.random.Generator:
    return np.random.default_rng((int(seed), ("train", "val").index(split)))


def _check_settings(label, train_steps, val_steps, max_path_length, seed, range_cap) -> None:
    if label not in LABELS:
        raise ConfigError(f"label source {label!r}: choose from {', '.join(LABELS)}")
    for name, value in (("train_steps", train_steps), ("val_steps", val_steps)):
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value <= 0:
            raise ConfigError(f"{name} must be a positive integer, got {value!r}")
    if not (isinstance(max_path_length, (int, float)) and math.isfinite(max_path_length) and max_path_length > 0):
        raise ConfigError(f"max_path_length must be a positive number, got {max_path_length!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    if range_cap is not None and not (isinstance(range_cap, (int, float)) and range_cap > 0):
        raise ConfigError(f"range_cap must be a positive number or None, got {range_cap!r}")


def build_datasets(maps: str | Path | None = None, cache_dir: str | Path | None = None, label: str = "wastar",
                   train_steps: int = TRAIN_STEPS, val_steps: int = VAL_STEPS,
                   max_path_length: float = MAX_PATH_LENGTH, seed: int = 0, range_cap: float | None = None,
                   progress: bool = False, refresh: bool = False) -> Datasets:
    """The Table I training and validation streams, built once and then loaded from the cache.

    ``maps``: a Moving AI folder (see :func:`pick_split_maps`) or None for the embedded
    generated maps; ``cache_dir``: the cache root (else ``$JAXNAV_CACHE``, else the user
    cache); ``label``: "wastar" (default), "field" or "astar"; ``refresh``: rebuild even on a cache hit.
    """
    from jaxnav.maps.generators import default_maps

    _check_settings(label, train_steps, val_steps, max_path_length, seed, range_cap)
    if maps is None:
        files = default_maps(cache_dir, splits=("train", "val"), progress=progress)
    else:
        files = pick_split_maps(maps)  # a missing folder: find_scenario_files' one-line error
    streams, info = {}, {}
    for split, steps in (("train", train_steps), ("val", val_steps)):
        t0 = time.perf_counter()
        pairs = [(grid, land_only(grid, scen)) for grid, scen in map(load_pair, files[split])]  # no water problems
        parts = split_key(pairs, split, steps, max_path_length, seed, label, range_cap)

        def build(pairs=pairs, steps=steps, split=split):
            stream = build_stream(pairs, steps, max_path_length, label, _split_seed(seed, split), range_cap, progress)
            return stream.to_arrays()

        arrays, hit = cache_mod.cached("dataset", parts, build, cache_dir, refresh=refresh)
        streams[split] = StepStream.from_arrays(arrays)
        info[split] = {"maps": [str(f) for f in files[split]], "cache": "hit" if hit else "miss",
                       "seconds": time.perf_counter() - t0,
                       "file": str(cache_mod.entry_path("dataset", parts, cache_dir))}
    return Datasets(streams["train"], streams["val"], info)


