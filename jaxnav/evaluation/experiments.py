"""The paper's online tests (Tables IV-VI, Figures 8-9) and ``python -m jaxnav.evaluate``.

Pipeline, one function each:

1. :func:`discover_families` groups the ``.map.scen`` files of the given folders into
   families (:func:`family_of`: ``maze-W``, ``random-P`` or the folder's name);
2. :func:`select_maps` and :func:`sample_problems` draw the test problems, seeded, under a
   :class:`SamplingRule` (``strict``: optimal length in (0, L]; ``paper``: the first 400
   lines of each file, optimal length 10..L);
3. :func:`run_astar` solves them on the host with :mod:`jaxnav.planning.astar`; :func:`run_agent`
   rolls every trained agent out on the same problems in one batch through
   :func:`jaxnav.sim.rollout.rollout`, and times one path alone;
4. :func:`evaluate_protocol` makes the rows of the tables, :func:`protocol_pieces` the
   "what moves the numbers" rows, :func:`success_curves` the success-vs-length curves;
5. :func:`main` writes ``results.md``, ``results.json``, curves (CSV + PNG) and example
   pictures into the run folder (via :mod:`jaxnav.reporting.tables` and :mod:`jaxnav.reporting.plots`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import sys
import time
import zlib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from jaxnav.cli import ArgumentParser, nonneg_int, positive_float, positive_int
from jaxnav.errors import ConfigError, JaxnavError, cli_main
from jaxnav.maps.mapio import GridMap, Scenarios, find_scenario_files, load_pair, read_scen
from jaxnav.moves import MOVE_NAMES
from jaxnav.reporting.tables import AgentStats, ablation_table, agent_label, family_table, summarize, wilson_interval, write_results

# --------------------------------------------------------------------------------------
# 1. Families

_MAZE = re.compile(r"maze\d+-(\d+)-\d+")
_RANDOM = re.compile(r"random\d+-(\d+)-\d+")


def family_of(map_name: str, folder_name: str) -> str:
    """``maze-W`` for ``maze512-W-N``, ``random-P`` for ``random512-P-N``, else ``folder_name``."""
    m = _MAZE.fullmatch(map_name)
    if m:
        return f"maze-{int(m.group(1))}"
    m = _RANDOM.fullmatch(map_name)
    if m:
        return f"random-{int(m.group(1))}"
    return folder_name


def _map_name_of_file(scen_path: Path) -> str:
    name = scen_path.name
    return name[: -len(".map.scen")] if name.endswith(".map.scen") else name


def discover_families(sources: Iterable[str | Path]) -> dict[str, list[Path]]:
    """``{family: [scenario files, sorted]}`` over ``sources`` (families sorted by name).

    A source is a folder (searched recursively for ``.map.scen`` files; their family falls
    back to the folder's name) or one ``.map.scen`` file (falling back to its folder's name).
    A folder that does not exist or holds no scenario file is a :class:`JaxnavError`.
    """
    families: dict[str, list[Path]] = {}
    for source in sources:
        source = Path(source)
        if source.is_file() and source.name.endswith(".map.scen"):
            files, label = [source], source.resolve().parent.name
        elif source.is_file():
            raise JaxnavError(f"{source}: not a folder and not a .map.scen file")
        else:
            files = find_scenario_files(source)
            if not files:
                raise JaxnavError(f"{source}: no .map.scen scenario files in this folder")
            label = source.resolve().name or str(source)
        for path in files:
            families.setdefault(family_of(_map_name_of_file(path), label), []).append(path)
    return {fam: sorted(set(paths)) for fam, paths in sorted(families.items())}


# --------------------------------------------------------------------------------------
# 2. Sampling

@dataclasses.dataclass(frozen=True)
class SamplingRule:
    """Which problems of a ``.scen`` are eligible: ``min_length <= optimal <= max_length``
    (``optimal > 0`` always: start and goal differ), among the first ``first_lines`` problems
    of each file when set."""

    max_length: float = 300.0
    min_length: float = 0.0
    first_lines: int | None = None

    def with_max(self, max_length: float) -> "SamplingRule":
        """The same rule with another length limit."""
        return dataclasses.replace(self, max_length=float(max_length))

    def describe(self) -> str:
        """A short human text of the rule."""
        lo = f"{self.min_length:g}" if self.min_length > 0 else "0 (exclusive)"
        text = f"optimal length {lo} to {self.max_length:g}"
        if self.first_lines is not None:
            text += f", first {self.first_lines} lines of each .scen"
        return text


def strict_sampling(max_length: float = 300.0) -> SamplingRule:
    """Problems drawn uniformly from every line with optimal length in (0, L]."""
    return SamplingRule(max_length=float(max_length))


def paper_sampling(max_length: float = 300.0) -> SamplingRule:
    """The authors' rule: the first 400 lines of each ``.scen``, optimal length 10 to L."""
    return SamplingRule(max_length=float(max_length), min_length=10.0, first_lines=400)


def eligible(scen: Scenarios, rule: SamplingRule) -> np.ndarray:
    """bool[N]: which problems of ``scen`` the rule admits."""
    ok = (scen.optimal > 0) & (scen.optimal >= rule.min_length) & (scen.optimal <= rule.max_length)
    if rule.first_lines is not None:
        ok &= np.arange(len(scen)) < rule.first_lines
    return ok


@dataclasses.dataclass(frozen=True, eq=False)
class Problems:
    """Test problems of one family, as arrays; ``map_index`` points into ``map_paths``.

    ``start``, ``goal``: i32[N, 2] (row, col); ``optimal``: f64[N]; ``line``: i32[N] (1-based
    line in its scenario file); ``map_index``: i32[N].
    """

    family: str
    map_paths: tuple[str, ...]  # the scenario files, in map-index order
    map_names: tuple[str, ...]
    map_index: np.ndarray  # i32[N]
    start: np.ndarray  # i32[N, 2]
    goal: np.ndarray  # i32[N, 2]
    optimal: np.ndarray  # f64[N]
    line: np.ndarray  # i32[N]

    def __len__(self) -> int:
        return int(self.map_index.shape[0])

    def keys(self) -> list[tuple[str, int]]:
        """``(map name, line)`` of every problem: what identifies a problem across runs."""
        return [(self.map_names[m], int(ln)) for m, ln in zip(self.map_index, self.line)]

    def take(self, index) -> "Problems":
        """The problems at ``index`` (int array or bool mask), same maps."""
        return dataclasses.replace(
            self, map_index=self.map_index[index], start=self.start[index], goal=self.goal[index],
            optimal=self.optimal[index], line=self.line[index],
        )


def _rng(seed: int, *words: str | int) -> np.random.Generator:
    """A generator keyed by the seed and stable words (family name, purpose), independent of order."""
    key = [int(seed) & 0xFFFFFFFF] + [zlib.crc32(w.encode()) if isinstance(w, str) else int(w) for w in words]
    return np.random.default_rng(key)


def read_scenarios(paths: Sequence[str | Path]) -> list[Scenarios]:
    """The scenario files ``paths``, read (and checked) without their maps."""
    return [read_scen(p) for p in paths]


def select_maps(
    family: str, scens: Sequence[Scenarios], rule: SamplingRule, paths_per_map: int, maps_per_family: int, seed: int
) -> list[int]:
    """Indices into ``scens`` of the maps to test on, sorted: up to ``maps_per_family``
    drawn (seeded) among the maps with at least ``paths_per_map`` eligible problems, topped
    up from maps with fewer when too few have enough."""
    counts = np.array([int(eligible(s, rule).sum()) for s in scens])
    rng = _rng(seed, family, "maps")
    enough = np.flatnonzero(counts >= paths_per_map)
    some = np.flatnonzero((counts > 0) & (counts < paths_per_map))
    chosen = list(rng.permutation(enough)[:maps_per_family])
    if len(chosen) < maps_per_family:
        chosen += list(rng.permutation(some)[: maps_per_family - len(chosen)])
    return sorted(int(i) for i in chosen)


def _problems(family: str, scens: Sequence[Scenarios], picks: Sequence[tuple[int, np.ndarray]]) -> Problems:
    """Gather ``picks`` (scenario index, problem indices) into one :class:`Problems`."""
    picks = [(i, np.asarray(rows, np.int64)) for i, rows in picks if len(rows)]
    parts = [scens[i].take(rows) for i, rows in picks]

    def cat(field, dtype, shape):
        return np.concatenate([field(s) for s in parts]).astype(dtype) if parts else np.zeros(shape, dtype)

    return Problems(
        family=family,
        map_paths=tuple(str(scens[i].path) for i, _ in picks),
        map_names=tuple(scens[i].map_name for i, _ in picks),
        map_index=np.concatenate([np.full(len(s), j, np.int32) for j, s in enumerate(parts)]) if parts
        else np.zeros(0, np.int32),
        start=cat(lambda s: s.start, np.int32, (0, 2)),
        goal=cat(lambda s: s.goal, np.int32, (0, 2)),
        optimal=cat(lambda s: s.optimal, np.float64, (0,)),
        line=cat(lambda s: s.lines, np.int32, (0,)),
    )


def sample_problems(
    family: str,
    scens: Sequence[Scenarios],
    rule: SamplingRule,
    paths_per_map: int = 5,
    maps_per_family: int = 10,
    seed: int = 0,
) -> Problems:
    """The table problems: ``paths_per_map`` eligible problems (seeded, without replacement)
    from each of the maps :func:`select_maps` picks. Same seed, same problems."""
    if paths_per_map < 1 or maps_per_family < 1:
        raise ConfigError(f"paths per map and maps per family must be >= 1, got {paths_per_map}, {maps_per_family}")
    chosen = select_maps(family, scens, rule, paths_per_map, maps_per_family, seed)
    picks = []
    for i in chosen:
        rows = np.flatnonzero(eligible(scens[i], rule))
        rng = _rng(seed, family, "problems", scens[i].map_name)
        picks.append((i, np.sort(rng.choice(rows, size=min(paths_per_map, rows.size), replace=False))))
    problems = _problems(family, scens, picks)
    if len(problems) == 0:
        raise JaxnavError(f"family {family}: no problem with {rule.describe()} in its scenario files")
    return problems


def sample_pooled(family: str, scens: Sequence[Scenarios], rule: SamplingRule, count: int, seed: int) -> Problems:
    """Up to ``count`` problems drawn uniformly (seeded, without replacement) from all the
    eligible problems of ``scens`` pooled: the problems of one point of a curve."""
    pool = [(i, np.flatnonzero(eligible(s, rule))) for i, s in enumerate(scens)]
    owner = np.concatenate([np.full(rows.size, i) for i, rows in pool]) if pool else np.zeros(0, int)
    flat = np.concatenate([rows for _, rows in pool]) if pool else np.zeros(0, int)
    rng = _rng(seed, family, "curve", int(round(rule.max_length * 1000)))
    take = np.sort(rng.choice(flat.size, size=min(count, flat.size), replace=False))
    picks = [(i, flat[take][owner[take] == i]) for i in range(len(scens))]
    return _problems(family, scens, picks)


def sample_nested(
    family: str, scens: Sequence[Scenarios], rule: SamplingRule, limits: Sequence[float], count: int, seed: int
) -> tuple[Problems, dict[float, np.ndarray]]:
    """The problems of a whole success-vs-length curve, drawn once: ``(problems, {L: index})``.

    One seeded permutation of every problem eligible under ``rule.with_max(max(limits))``;
    the point at limit ``L`` takes the first ``count`` problems of that order with optimal
    length <= L, so each point is a uniform sample (without replacement) of its own eligible
    problems, and the points share problems (far fewer distinct problems to solve).
    """
    top = rule.with_max(max(limits))
    owner = np.concatenate([np.full(int(eligible(s, top).sum()), i) for i, s in enumerate(scens)])
    rows = np.concatenate([np.flatnonzero(eligible(s, top)) for s in scens])
    optimal = np.concatenate([s.optimal[eligible(s, top)] for s in scens])
    order = _rng(seed, family, "curve").permutation(rows.size)
    chosen: dict[float, np.ndarray] = {}
    for limit in limits:
        hits = order[optimal[order] <= limit][:count]
        chosen[float(limit)] = hits
    union = np.unique(np.concatenate(list(chosen.values()))) if chosen else np.zeros(0, int)
    picks = [(i, rows[union[owner[union] == i]]) for i in range(len(scens))]
    problems = _problems(family, scens, picks)
    # ``_problems`` keeps the union's order within each map; map flat positions to it.
    position = {(int(owner[u]), int(rows[u])): k for k, u in enumerate(_union_order(union, owner, rows))}
    index = {limit: np.array(sorted(position[(int(owner[u]), int(rows[u]))] for u in hits), np.int64)
             for limit, hits in chosen.items()}
    return problems, index


def _union_order(union: np.ndarray, owner: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``union`` in the order :func:`_problems` lays problems out: by map, then by row."""
    return union[np.lexsort((rows[union], owner[union]))]


# --------------------------------------------------------------------------------------
# 3. Running A* and the agents

@dataclasses.dataclass(frozen=True)
class AStarSettings:
    """How A* is run: heuristic ``weight`` and corner rule (strict: 1, no; paper: 25, yes)."""

    weight: float = 1.0
    cut_corners: bool = False

    def describe(self) -> str:
        """A short human text."""
        corners = "corner cutting" if self.cut_corners else "no corner cutting"
        return f"A* weight {self.weight:g}, {corners}"


@dataclasses.dataclass(frozen=True, eq=False)
class Outcomes:
    """Per-problem outcomes of one agent on one :class:`Problems` (N problems).

    ``success``, ``collision``, ``timeout``: bool[N]; ``length``: f64[N] travelled (A*: the
    path found); ``expanded``: f64[N] (A*: nodes expanded; online agent: steps taken);
    ``cells``: optional list of N i32[L_i, 2] visited cells.
    """

    agent: str
    success: np.ndarray
    collision: np.ndarray
    timeout: np.ndarray
    length: np.ndarray
    expanded: np.ndarray
    seconds_alone: float  # per path, run alone
    seconds_batched: float  # per path, amortized over a big batch
    cells: list | None = None


class MapCache:
    """Maps and scenario files read once per evaluation, by scenario path."""

    def __init__(self):
        self._pairs: dict[str, tuple[GridMap, Scenarios]] = {}
        self._scens: dict[str, Scenarios] = {}

    def scenarios(self, paths: Sequence[str | Path]) -> list[Scenarios]:
        """The scenario files ``paths`` (read without their maps)."""
        out = []
        for p in paths:
            key = str(p)
            if key not in self._scens:
                self._scens[key] = read_scen(p)
            out.append(self._scens[key])
        return out

    def grid(self, scen_path: str | Path) -> GridMap:
        """The map beside ``scen_path``, checked against its scenarios."""
        key = str(scen_path)
        if key not in self._pairs:
            self._pairs[key] = load_pair(scen_path)
        return self._pairs[key][0]

    def grids(self, problems: Problems) -> list[GridMap]:
        """The maps of ``problems``, in map-index order."""
        return [self.grid(p) for p in problems.map_paths]


def run_astar(problems: Problems, grids: Sequence[GridMap], settings: AStarSettings,
              keep_cells: bool = False) -> tuple[Outcomes, np.ndarray]:
    """A* on every problem, timed one by one on the host: ``(outcomes, steps i32[N])``.

    ``steps`` is the number of moves of each path found (-1 if unreachable).
    """
    from jaxnav.planning.astar import astar, make_workspace

    n = len(problems)
    length = np.full(n, np.inf)
    expanded = np.zeros(n)
    steps = np.full(n, -1, np.int32)
    seconds = np.zeros(n)
    cells: list | None = [None] * n if keep_cells else None
    workspaces = {}
    warm = np.zeros((3, 3), bool)
    astar(warm, (0, 0), (2, 2), settings.weight, settings.cut_corners)  # compile outside the clock
    for i in range(n):
        m = int(problems.map_index[i])
        blocked = grids[m].blocked
        ws = workspaces.get(m)
        if ws is None:
            ws = workspaces[m] = make_workspace(blocked)
        t0 = time.perf_counter()
        res = astar(blocked, problems.start[i], problems.goal[i], settings.weight, settings.cut_corners, workspace=ws)
        seconds[i] = time.perf_counter() - t0
        length[i], expanded[i] = res.length, res.expanded
        if math.isfinite(res.length):
            steps[i] = len(res.actions)
        if cells is not None:
            cells[i] = np.asarray(res.cells, np.int32)
    ok = np.isfinite(length)
    mean_seconds = float(seconds.mean()) if n else float("nan")
    out = Outcomes("astar", ok, np.zeros(n, bool), ~ok, length, expanded, mean_seconds, mean_seconds, cells)
    return out, steps


def astar_steps(problems: Problems, grids: Sequence[GridMap]) -> np.ndarray:
    """i32[N]: moves of the optimal A* path of each problem (no corner cutting): the strict budget's base."""
    from jaxnav.planning.astar import astar, make_workspace

    out = np.full(len(problems), -1, np.int32)
    workspaces = {}
    for i in range(len(problems)):
        m = int(problems.map_index[i])
        ws = workspaces.get(m)
        if ws is None:
            ws = workspaces[m] = make_workspace(grids[m].blocked)
        res = astar(grids[m].blocked, problems.start[i], problems.goal[i], workspace=ws)
        if math.isfinite(res.length):
            out[i] = len(res.actions)
    return out


def scenario_batch(problems: Problems, bank, steps: np.ndarray):
    """The :class:`jaxnav.sim.bank.ScenarioBatch` of ``problems`` (maps by name in ``bank``)."""
    from jaxnav.sim.bank import ScenarioBatch

    index = np.array([bank.index_of(name) for name in problems.map_names], np.int32)
    return ScenarioBatch(
        map_index=index[problems.map_index] if len(problems) else np.zeros(0, np.int32),
        start=np.asarray(problems.start, np.int32),
        goal=np.asarray(problems.goal, np.int32),
        optimal=np.asarray(problems.optimal, np.float32),
        astar_steps=np.asarray(steps, np.int32),
    )


class BankCache:
    """Map banks built once per set of maps (by scenario path), shared by every run on them."""

    def __init__(self, cache: MapCache):
        self.cache = cache
        self._banks: dict[tuple[str, ...], object] = {}

    def bank_for(self, parts: Sequence[Problems]):
        """A bank holding every map of ``parts`` (the maps of several families at once)."""
        from jaxnav.sim.bank import build_bank

        paths = tuple(sorted({p for part in parts for p in part.map_paths}))
        if paths not in self._banks:
            self._banks[paths] = build_bank([self.cache.grid(p) for p in paths])
        return self._banks[paths]


@dataclasses.dataclass(frozen=True, eq=False)
class Packed:
    """The problems of several families as ONE scenario batch on one bank: one compiled
    rollout per agent serves every family. ``slices[i]`` are ``parts[i]``'s rows."""

    parts: tuple[Problems, ...]
    slices: tuple[slice, ...]
    bank: object  # jaxnav.sim.bank.MapBank
    batch: object  # jaxnav.sim.bank.ScenarioBatch

    def part_batch(self, i: int):
        """The scenario rows of family ``i``."""
        return self.batch.take(np.arange(self.slices[i].start, self.slices[i].stop))


def pack_families(parts: Sequence[Problems], steps: Sequence[np.ndarray], banks: BankCache) -> Packed:
    """One bank and one batch for all ``parts`` (``steps[i]``: i32[N_i] A* step counts)."""
    bank = banks.bank_for(parts)
    batches = [scenario_batch(p, bank, s) for p, s in zip(parts, steps)]
    import jax

    batch = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *batches)
    ends = np.cumsum([0] + [len(p) for p in parts])
    slices = tuple(slice(int(a), int(b)) for a, b in zip(ends[:-1], ends[1:]))
    return Packed(tuple(parts), slices, bank, batch)


def _block(tree):
    import jax

    return jax.block_until_ready(tree)


def _device_count() -> int:
    import jax

    return len(jax.local_devices())


def _device_like(placed, host):
    """``host`` put on the devices the way ``placed`` is (same sharding)."""
    import jax

    return jax.tree_util.tree_map(lambda p, h: jax.device_put(np.asarray(h), p.sharding), placed, host)


class AgentTimer:
    """Times one agent per path, two ways, compiling each program once for every family:
    *alone* (a batch of 1 per device, median of ``repeats`` runs of each timed problem) and
    *batched* (exactly ``batch_rows`` paths in one batch, the family's problems repeated)."""

    def __init__(self, policy, params, bank, protocol, max_steps: int, batch_rows: int, repeats: int = 3):
        self.policy, self.params, self.bank, self.protocol = policy, params, bank, protocol
        self.max_steps, self.repeats = max_steps, repeats
        ndev = _device_count()
        self.batch_rows = -(-max(batch_rows, 1) // ndev) * ndev
        self._one = self._big = None

    def _run(self, which: str, host_batch) -> float:
        from jaxnav.sim.rollout import lower_rollout

        slot = getattr(self, which)
        if slot is None:
            compiled, args = lower_rollout(self.policy, self.params, self.bank, host_batch, self.protocol,
                                           max_steps=self.max_steps)
            setattr(self, which, (compiled, args))
            _block(compiled(*args))  # a first run: allocations, caches
        else:
            compiled, args = slot
            args = args[:2] + (_device_like(args[2], host_batch),)
        runs = []
        for _ in range(self.repeats if which == "_one" else 1):
            t0 = time.perf_counter()
            _block(compiled(*args))
            runs.append(time.perf_counter() - t0)
        return float(np.median(runs))

    def alone(self, batch, paths: int) -> float:
        """Mean seconds of one path run alone, over ``paths`` problems spread evenly over ``batch``."""
        n = len(batch)
        if n == 0 or paths <= 0:
            return float("nan")
        chosen = np.unique(np.linspace(0, n - 1, min(paths, n)).round().astype(int))
        ndev = _device_count()
        return float(np.mean([self._run("_one", batch.take(np.full(ndev, i))) for i in chosen]))

    def batched(self, batch) -> float:
        """Seconds per path amortized over one batch of ``batch_rows`` paths (``batch`` repeated)."""
        if len(batch) == 0:
            return float("nan")
        return self._run("_big", batch.take(np.resize(np.arange(len(batch)), self.batch_rows))) / self.batch_rows


def _trim_path(cells: np.ndarray, steps: int) -> np.ndarray:
    """The visited cells up to the last step taken (i32[steps + 1, 2]); repeats dropped."""
    path = np.asarray(cells[: steps + 1], np.int32)
    if len(path) > 1:
        keep = np.concatenate([[True], np.any(path[1:] != path[:-1], axis=1)])
        path = path[keep]
    return path


def timed_rollout(policy, params, bank, batch, protocol):
    """One batched rollout, compiled apart: ``(RolloutResult, compile seconds, run seconds)``."""
    from jaxnav.sim.rollout import RolloutResult, lower_rollout

    t0 = time.perf_counter()
    compiled, args = lower_rollout(policy, params, bank, batch, protocol)
    t1 = time.perf_counter()
    out = _block(compiled(*args))
    t2 = time.perf_counter()
    n = len(batch)
    res = RolloutResult(*(None if a is None else np.asarray(a)[:n] for a in out))
    return res, t1 - t0, t2 - t1


def run_agent(name: str, policy, params, packed: Packed, protocol, timing: tuple[int, int] | None = (50, 2048),
              record_cells: bool = True) -> list[Outcomes]:
    """Roll ``policy`` out on every family of ``packed`` in one batch (cells recorded), and
    time it per family alone and amortized; one :class:`Outcomes` per family.

    ``timing``: (problems timed alone per family, batch size of the amortized time), or None.
    """
    from jaxnav.sim.rollout import loop_length, rollout

    res = rollout(policy, params, packed.bank, packed.batch, protocol, record_cells=record_cells)
    timer = None
    if timing is not None:
        timer = AgentTimer(policy, params, packed.bank, protocol, loop_length(protocol, packed.batch), timing[1])
    out = []
    for i, rows in enumerate(packed.slices):
        cells = None
        if res.cells is not None:
            cells = [_trim_path(res.cells[j], int(res.steps[j])) for j in range(rows.start, rows.stop)]
        alone = batched = float("nan")
        if timer is not None:
            fam_batch = packed.part_batch(i)
            alone, batched = timer.alone(fam_batch, timing[0]), timer.batched(fam_batch)
        out.append(Outcomes(
            agent=name,
            success=np.asarray(res.success[rows], bool),
            collision=np.asarray(res.collision[rows], bool),
            timeout=np.asarray(res.timeout[rows], bool),
            length=np.asarray(res.length[rows], np.float64),
            expanded=np.asarray(res.steps[rows], np.float64),
            seconds_alone=alone,
            seconds_batched=batched,
            cells=cells,
        ))
    return out


# --------------------------------------------------------------------------------------
# 4. Protocols, tables, pieces, curves

PROTOCOL_NAMES = ("strict", "paper")


@dataclasses.dataclass(frozen=True)
class ProtocolSpec:
    """Everything a protocol fixes: the simulator's rules, the sampling, A*'s settings and
    which problems the averages cover (``all``, or ``solved``: the agent's own successes)."""

    name: str
    protocol: object  # jaxnav.sim.env.Protocol
    sampling: SamplingRule
    astar: AStarSettings
    average_over: str

    def describe(self) -> str:
        """The protocol, move rule and step budget in words (stated on every table and plot)."""
        return describe_protocol(self.protocol) + f"; {self.astar.describe()}; averages over {self._averages()}"

    def _averages(self) -> str:
        return "all problems" if self.average_over == "all" else "the problems each agent solved (the paper's way)"


def describe_protocol(protocol) -> str:
    """The simulator rules of a :class:`jaxnav.sim.env.Protocol` in words."""
    move = ("masked: the most probable legal move" if protocol.move_rule == "masked"
            else "plain argmax: an illegal move is a collision")
    corners = "diagonals may cut corners" if protocol.cut_corners else "no corner cutting"
    goal = ("success = the goal cell itself" if protocol.goal_radius == 0
            else f"success = within euclidean distance {protocol.goal_radius:g} of the goal")
    budget = (f"step budget {protocol.budget_steps} steps (absolute)" if protocol.budget_steps is not None
              else f"step budget {protocol.budget_factor:g}x the optimal A* path's steps")
    cap = "" if protocol.range_cap is None else f"; observed ranges capped at {protocol.range_cap:g}"
    return f"protocol `{protocol.name}`: move rule {move}; {corners}; {goal}; {budget}{cap}"


def short_protocol(protocol) -> str:
    """The simulator rules in a few words: move rule, corners, goal radius, budget."""
    budget = f"{protocol.budget_steps} steps" if protocol.budget_steps is not None else f"{protocol.budget_factor:g}x A* steps"
    corners = "corner cutting" if protocol.cut_corners else "no corner cutting"
    return f"{protocol.move_rule}, {corners}, goal radius {protocol.goal_radius:g}, budget {budget}"


def protocol_spec(name: str, max_length: float = 300.0) -> ProtocolSpec:
    """The ``strict`` (default) or ``paper`` protocol with length limit ``max_length``."""
    from jaxnav.sim.env import Protocol

    if name == "strict":
        return ProtocolSpec("strict", Protocol.strict(), strict_sampling(max_length), AStarSettings(1.0, False), "all")
    if name == "paper":
        return ProtocolSpec("paper", Protocol.paper(), paper_sampling(max_length), AStarSettings(25.0, True), "solved")
    raise ConfigError(f"protocol {name!r} is not one of {', '.join(PROTOCOL_NAMES)}")


@dataclasses.dataclass(frozen=True)
class EvalSettings:
    """Plain values of one evaluation (read from the command line at the entry point)."""

    paths_per_map: int = 5
    maps_per_family: int = 10
    max_length: float = 300.0
    seed: int = 0
    time_paths: int = 50  # problems timed alone per family and agent (0: no agent timing)
    timing_batch: int = 2048  # batch size of the amortized time
    curve_lengths: tuple[float, ...] = tuple(float(x) for x in range(25, 301, 25))
    curve_paths: int = 2000  # problems per curve point (at most)
    piece_paths: int = 1000  # problems per protocol-piece measurement (at most)


@dataclasses.dataclass(frozen=True, eq=False)
class FamilyResult:
    """The table of one family under one protocol, with its per-problem outcomes."""

    family: str
    problems: Problems
    maps: tuple[int, ...]  # the selected scenario files (indices into the family's list)
    outcomes: dict[str, Outcomes]  # "astar" and every agent
    stats: dict[str, AgentStats]  # the table rows (and the JSON), same keys
    astar_on_solved: dict[str, AgentStats]  # A* averaged over each agent's solved problems


def _stats(out: Outcomes, average_over: str, mask=None):

    if average_over == "solved" and mask is None:
        mask = out.success
    return summarize(out.agent, out.success, out.collision, out.timeout, out.length, out.expanded,
                     out.seconds_alone, out.seconds_batched, average_over=mask,
                     averaged_over="all" if mask is None else "solved")


def evaluate_protocol(spec: ProtocolSpec, families: Mapping[str, Sequence[Path]], agents: Mapping[str, tuple],
                      settings: EvalSettings, banks: BankCache, timing: bool = True) -> list[FamilyResult]:
    """The tables of one protocol: A* and every agent on the same sampled problems of each
    family; all families' problems go through each agent as one batch."""
    cache = banks.cache
    parts, selected, astar_outs, budget_steps = [], [], [], []
    optimal_astar = spec.astar.weight == 1.0 and not spec.astar.cut_corners
    for family in _progress(list(families), f"{spec.name}: A*"):
        scens = cache.scenarios(families[family])
        problems = sample_problems(family, scens, spec.sampling, settings.paths_per_map, settings.maps_per_family,
                                   settings.seed)
        selected.append(tuple(select_maps(family, scens, spec.sampling, settings.paths_per_map,
                                          settings.maps_per_family, settings.seed)))
        grids = cache.grids(problems)
        astar_out, found_steps = run_astar(problems, grids, spec.astar, keep_cells=True)
        parts.append(problems)
        astar_outs.append(astar_out)
        budget_steps.append(found_steps if optimal_astar else astar_steps(problems, grids))
    packed = pack_families(parts, budget_steps, banks)
    per_agent = {}
    for name, (policy, params) in _progress(list(agents.items()), f"{spec.name}: agents"):
        per_agent[name] = run_agent(name, policy, params, packed, spec.protocol,
                                    timing=(settings.time_paths, settings.timing_batch)
                                    if timing and settings.time_paths else None)
    results = []
    for i, family in enumerate(families):
        outcomes = {"astar": astar_outs[i], **{name: outs[i] for name, outs in per_agent.items()}}
        stats = {"astar": _stats(astar_outs[i], "all")}
        stats.update({name: _stats(outcomes[name], spec.average_over) for name in agents})
        on_solved = {name: _stats(astar_outs[i], "solved", outcomes[name].success) for name in agents}
        results.append(FamilyResult(family, parts[i], selected[i], outcomes, stats, on_solved))
    return results


def piece_variants(max_length: float):
    """The protocol pieces, one at a time: ``[(variant label, env Protocol, SamplingRule)]``,
    from ``strict`` towards ``paper`` and back."""
    from jaxnav.sim.env import Protocol

    strict, paper = Protocol.strict(), Protocol.paper()
    s_rule, p_rule = strict_sampling(max_length), paper_sampling(max_length)
    r = dataclasses.replace
    return [
        ("strict", strict, s_rule),
        ("strict + corner cutting", r(strict, name="strict+corners", cut_corners=True), s_rule),
        ("strict + goal radius 1", r(strict, name="strict+radius", goal_radius=1.0), s_rule),
        ("strict + 1000-step budget", r(strict, name="strict+budget", budget_factor=None, budget_steps=1000), s_rule),
        ("strict + plain argmax", r(strict, name="strict+argmax", move_rule="argmax"), s_rule),
        ("strict + paper sampling", strict, p_rule),
        ("paper", paper, p_rule),
        ("paper - corner cutting", r(paper, name="paper-corners", cut_corners=False), p_rule),
        ("paper - goal radius (cell itself)", r(paper, name="paper-radius", goal_radius=0.0), p_rule),
        ("paper - 1000 steps (2x A* steps)", r(paper, name="paper-budget", budget_steps=None, budget_factor=2.0), p_rule),
        ("paper with legal-move masking", r(paper, name="paper-masked", move_rule="masked"), p_rule),
        ("paper with strict sampling", paper, s_rule),
    ]


def _family_scens(cache: MapCache, families: Mapping[str, Sequence[Path]], maps: Mapping[str, Sequence[int]]):
    """``{family: the selected Scenarios}``."""
    return {f: [cache.scenarios(families[f])[i] for i in maps[f]] for f in families}


def protocol_pieces(families: Mapping[str, Sequence[Path]], maps: Mapping[str, Sequence[int]],
                    agents: Mapping[str, tuple], settings: EvalSettings, banks: BankCache,
                    variants: Sequence[tuple] | None = None) -> list[dict]:
    """What moves the numbers: every agent under each protocol of ``variants`` (default
    :func:`piece_variants`), on the same pooled problems per sampling rule (up to
    ``piece_paths`` per family from its ``maps``). Rows: family, agent, variant, stats,
    settings, timings."""
    cache = banks.cache
    variants = piece_variants(settings.max_length) if variants is None else variants
    scens = _family_scens(cache, families, maps)
    pools: dict[SamplingRule, Packed | None] = {}
    rows = []
    for label, protocol, rule in _progress(list(variants), "protocol pieces"):
        if rule not in pools:
            parts = [sample_pooled(f, scens[f], rule, settings.piece_paths, settings.seed) for f in families]
            parts = [p for p in parts if len(p)]
            pools[rule] = None if not parts else pack_families(
                parts, [astar_steps(p, cache.grids(p)) for p in parts], banks)
        packed = pools[rule]
        if packed is None:
            continue
        for name, (policy, params) in agents.items():
            res, compile_s, run_s = timed_rollout(policy, params, packed.bank, packed.batch, protocol)
            for part, sl in zip(packed.parts, packed.slices):
                out = Outcomes(name, res.success[sl], res.collision[sl], res.timeout[sl],
                               np.asarray(res.length[sl], np.float64), np.asarray(res.steps[sl], np.float64),
                               float("nan"), run_s / len(packed.batch))
                rows.append({"family": part.family, "agent": name, "variant": label, "stats": _stats(out, "all"),
                             "directions": direction_breakdown(part, res.success[sl]),
                             "settings": short_protocol(protocol) + "; " + rule.describe(),
                             "compile_s": compile_s, "run_s": run_s, "batch": len(packed.batch)})
    rows.sort(key=lambda r: (r["family"], r["agent"]))  # stable: variants stay in order
    return rows


def direction_breakdown(problems: Problems, success) -> list[list[int]]:
    """``[[solved, problems]] * 8``: success by the start's goal direction, in move order
    (sector ``k`` = within 22.5 degrees of move ``k``; sector 4, west, is where the angle
    input wraps from +pi to -pi)."""
    delta = (problems.goal - problems.start).astype(np.float64)
    sector = np.round(np.arctan2(delta[:, 0], delta[:, 1]) / (np.pi / 4)).astype(int) % 8
    success = np.asarray(success, bool)
    return [[int(success[sector == k].sum()), int((sector == k).sum())] for k in range(8)]


def success_curves(spec: ProtocolSpec, families: Mapping[str, Sequence[Path]], maps: Mapping[str, Sequence[int]],
                   agents: Mapping[str, tuple], settings: EvalSettings, banks: BankCache) -> tuple[list, list[dict]]:
    """Success rate vs maximum optimal path length (Figures 8, 9) for every agent and family:
    ``(curve points, timings)``; each point from up to ``curve_paths`` problems, all
    families and limits in one batch per agent."""
    from jaxnav.reporting.plots import CurvePoint

    cache = banks.cache
    scens = _family_scens(cache, families, maps)
    limits = [float(x) for x in settings.curve_lengths]
    parts, indices = [], []
    for f in families:
        problems, index = sample_nested(f, scens[f], spec.sampling, limits, settings.curve_paths, settings.seed)
        if len(problems):
            parts.append(problems)
            indices.append(index)
    if not parts:
        return [], []
    absolute = spec.protocol.budget_steps is not None
    steps = [np.zeros(len(p), np.int32) if absolute else astar_steps(p, cache.grids(p)) for p in parts]
    packed = pack_families(parts, steps, banks)
    points, timings = [], []
    for name, (policy, params) in agents.items():
        res, compile_s, run_s = timed_rollout(policy, params, packed.bank, packed.batch, spec.protocol)
        timings.append({"agent": name, "problems": len(packed.batch), "compile_s": compile_s, "run_s": run_s,
                        "families": [p.family for p in parts]})
        for part, sl, index in zip(parts, packed.slices, indices):
            success = res.success[sl]
            for limit in limits:
                idx = index[limit]
                if idx.size:
                    k, n = int(success[idx].sum()), int(idx.size)
                    points.append(CurvePoint(part.family, name, limit, n, k, *wilson_interval(k, n)))
    return points, timings


# --------------------------------------------------------------------------------------
# 5. Report, pictures and the command line

def pick_examples(result: FamilyResult, agent: str, grids: Sequence[GridMap], successes: int = 2,
                  failures: int = 4) -> list:
    """Up to ``successes`` solved and ``failures`` failed problems of ``agent``, as pictures."""
    from jaxnav.reporting.plots import PathExample

    out = result.outcomes[agent]
    astar_out = result.outcomes["astar"]
    if out.cells is None:
        return []
    solved = np.flatnonzero(out.success)[:successes]
    failed = np.flatnonzero(~out.success)[:failures]
    examples = []
    for i in list(solved) + list(failed):
        kind = "success" if out.success[i] else "collision" if out.collision[i] else "timeout"
        p = result.problems
        name = p.map_names[int(p.map_index[i])]
        examples.append(PathExample(
            title=f"{name} line {int(p.line[i])}: {kind}\noptimal {p.optimal[i]:.1f}, "
                  f"{agent} {int(out.expanded[i])} steps",
            blocked=grids[int(p.map_index[i])].blocked,
            start=tuple(int(v) for v in p.start[i]), goal=tuple(int(v) for v in p.goal[i]),
            astar_cells=astar_out.cells[i] if astar_out.cells is not None else np.zeros((0, 2), np.int32),
            agent_cells=out.cells[i], outcome=kind, agent=agent,
        ))
    return examples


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


def _lengths(text: str) -> tuple[float, ...]:
    parts = [p for p in text.replace(" ", "").split(",") if p]
    if not parts:
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated lengths, e.g. 25,50,100")
    return tuple(sorted({positive_float(p) for p in parts}))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m jaxnav.evaluate``."""
    p = ArgumentParser(
        prog="python -m jaxnav.evaluate",
        description="The paper's online tests: A* and every trained agent of a run on the same sampled problems "
                    "(Tables IV-VI), optional success-vs-length curves (Figures 8-9) and protocol pieces; "
                    "writes results.md, results.json and pictures into the run folder.")
    p.add_argument("--run", required=True, type=Path, help="the training run folder (python -m jaxnav.train)")
    p.add_argument("--maps", nargs="+", type=Path, metavar="DIR",
                   help="Moving AI folders or .map.scen files (default: freshly generated test maps maze-8, random-25)")
    p.add_argument("--paths-per-map", type=positive_int, default=5, metavar="N", help="problems per map (default 5)")
    p.add_argument("--maps-per-family", type=positive_int, default=10, metavar="M", help="maps per family (default 10)")
    p.add_argument("--max-length", type=positive_float, default=300.0, metavar="L",
                   help="longest optimal path length drawn (default 300)")
    p.add_argument("--seed", type=nonneg_int, default=0, metavar="S", help="problem sampling seed (default 0)")
    p.add_argument("--protocol", choices=("strict", "paper", "both"), default="strict",
                   help="strict (default), paper (the authors' rules) or both side by side")
    p.add_argument("--curves", action="store_true", help="also success rate vs max path length (CSV + PNG)")
    p.add_argument("--curve-lengths", type=_lengths, default=EvalSettings.curve_lengths, metavar="L1,L2,...",
                   help="length limits of the curves (default 25,50,...,300)")
    p.add_argument("--curve-paths", type=positive_int, default=2000, metavar="N",
                   help="problems per curve point, at most (default 2000)")
    p.add_argument("--pieces", action="store_true",
                   help="also measure the protocol pieces one at a time (corner cutting, goal radius, budget, "
                        "move rule, sampling)")
    p.add_argument("--piece-paths", type=positive_int, default=1000, metavar="N",
                   help="problems per protocol piece, at most (default 1000)")
    p.add_argument("--time-paths", type=nonneg_int, default=50, metavar="N",
                   help="problems timed alone, batch of 1, per family and agent (default 50; 0: no agent timing)")
    p.add_argument("--timing-batch", type=positive_int, default=2048, metavar="N",
                   help="batch size of the amortized time (default 2048)")
    p.add_argument("--no-plots", action="store_true", help="write no PNG files")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    return p


def _progress(items, desc: str, total: int | None = None):
    from tqdm import tqdm

    return tqdm(items, desc=desc, total=total, file=sys.stderr, leave=False,
                disable=None)  # None: off when stderr is not a terminal


def default_test_maps() -> list[Path]:
    """The scenario files of the generated test maps (maze-8, random-25), never the training maps."""
    from jaxnav.maps.generate import default_maps

    return list(default_maps(splits=("test",), progress=True)["test"])


def load_agents(run_dir: str | Path):
    """``(run, {name: (Policy, params)})`` of a finished run folder (one-line error when it is not one)."""
    from jaxnav.training.runs import load_run

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise JaxnavError(f"{run_dir}: no such run folder")
    run = load_run(run_dir)
    if not run.agents:
        raise JaxnavError(f"{run_dir}: the run has no trained models")
    return run, dict(run.agents)


def training_scenario_files(run) -> set[Path]:
    """The resolved ``.map.scen`` paths a run trained and validated on (without generating anything)."""
    data = run.config.data
    try:
        if data.maps is not None or getattr(data, "mix", None) is not None:
            from jaxnav.data.dataset import pick_split_maps
            from jaxnav.maps.mixture import mixture_folder

            folder = data.maps if data.maps is not None else mixture_folder(data.mix, data.mix_size, data.cache_dir)
            splits = pick_split_maps(folder)
            return {Path(p).resolve() for paths in splits.values() for p in paths}
        from jaxnav.maps.generate import DEFAULT_SPLITS, default_maps_folder

        folder = default_maps_folder(data.cache_dir)
        return {(folder / f"{spec.name}.map.scen").resolve() for split in ("train", "val")
                for spec in DEFAULT_SPLITS[split]}
    except JaxnavError:
        return set()  # the training folder is gone or changed: nothing to compare against


def drop_training_maps(families: Mapping[str, Sequence[Path]], trained: set[Path]):
    """``(families without the run's training and validation maps, the dropped files)``."""
    kept, dropped = {}, []
    for family, paths in families.items():
        rest = [p for p in paths if Path(p).resolve() not in trained]
        dropped += [p for p in paths if Path(p).resolve() in trained]
        if rest:
            kept[family] = rest
    return kept, dropped


@dataclasses.dataclass(frozen=True, eq=False)
class Evaluation:
    """Everything one ``evaluate`` call measured (what results.md / results.json are made of)."""

    specs: tuple[ProtocolSpec, ...]
    tables: dict[str, list[FamilyResult]]  # protocol -> one result per family
    pieces: list[dict]
    curves: dict[str, list]  # protocol -> curve points
    curve_timings: dict[str, list[dict]]
    files: dict[str, str]  # what was written, by role
    cache: MapCache  # the maps read (for the pictures)


def evaluate(agents: Mapping[str, tuple], families: Mapping[str, Sequence[Path]], protocols: Sequence[str],
             settings: EvalSettings, curves: bool = False, pieces: bool = False, timing: bool = True) -> Evaluation:
    """Every protocol's tables (and optionally curves and pieces) over ``families``; no files written."""
    cache = MapCache()
    banks = BankCache(cache)
    specs = tuple(protocol_spec(name, settings.max_length) for name in protocols)
    tables: dict[str, list[FamilyResult]] = {}
    curve_points: dict[str, list] = {}
    curve_timings: dict[str, list[dict]] = {}
    for spec in specs:
        tables[spec.name] = evaluate_protocol(spec, families, agents, settings, banks, timing)
        if curves:
            maps = {res.family: res.maps for res in tables[spec.name]}
            curve_points[spec.name], curve_timings[spec.name] = success_curves(spec, families, maps, agents,
                                                                               settings, banks)
    piece_rows: list[dict] = []
    if pieces:
        maps = {res.family: res.maps for res in tables[specs[0].name]}
        piece_rows = protocol_pieces(families, maps, agents, settings, banks)
    return Evaluation(specs, tables, piece_rows, curve_points, curve_timings, {}, cache)


def quick_evaluate(run_dir: str | Path, maps: Sequence[str | Path] | None = None) -> str:
    """A short online check after training (``python -m jaxnav.train`` calls it): the strict
    tables on the generated test maps (or ``maps``), no timing, nothing written; returns text."""
    _, agents = load_agents(run_dir)
    families = discover_families(maps if maps else default_test_maps())
    ev = evaluate(agents, families, ["strict"], EvalSettings(time_paths=0), timing=False)
    lines = ["online check (strict protocol, 5 paths from each of up to 10 test maps per family):"]
    for res in ev.tables["strict"]:
        parts = [f"{name} {100 * st.success_rate:.0f}% [{100 * st.interval[0]:.0f}-{100 * st.interval[1]:.0f}]"
                 for name, st in res.stats.items()]
        lines.append(f"  {res.family} ({len(res.problems)} problems): " + ", ".join(parts))
    lines.append(f"full report: python -m jaxnav.evaluate --run {run_dir} --protocol both --curves")
    return "\n".join(lines)


def results_markdown(ev: Evaluation, settings: EvalSettings, command: str, run_dir: Path) -> str:
    """The whole ``results.md``."""
    lines = [
        "# Online tests (Tables IV-VI)",
        "",
        f"Run `{run_dir}`; made by `{command}`.",
        "",
        "Agents: A* on the host (wall time per problem) and every trained model of the run through the batched "
        "simulator. *Average nodes expanded* is A*'s expansions and, for an online agent, the steps it took. "
        "Time *alone*: one path rolled out by itself (a batch of 1, compiled apart, median of 3 runs, mean over "
        f"{settings.time_paths} problems); *batched*: amortized over one batch of at least {settings.timing_batch} "
        "paths. The 95% interval is Wilson's. The paper's columns repeat Tables IV-VI (50 paths, 5 from each of "
        "10 maps, length <= 300).",
        "",
    ]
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
            protocols[spec.name]["curves"] = [dataclasses.asdict(p) | {"success_rate": p.rate} for p in ev.curves[spec.name]]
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
    }


def json_summary(ev: Evaluation) -> dict:
    """The ``--json`` line: one protocol's exact shape, or ``{"protocols": {NAME: that shape}}`` for both."""
    from jaxnav.reporting.tables import json_line

    objs = {spec.name: json_line(spec.name, {r.family: r.stats for r in ev.tables[spec.name]}) for spec in ev.specs}
    if len(objs) == 1:
        return next(iter(objs.values()))
    return {"protocols": objs}


def write_pictures(ev: Evaluation, run, out_dir: Path, cache_grids) -> dict[str, str]:
    """Example maps, curves (CSV + PNG) and training curves into ``out_dir``; ``{role: path}``."""
    from jaxnav.fileio import atomic_write_text
    from jaxnav.reporting import plots

    files: dict[str, str] = {}
    for spec in ev.specs:
        for res in ev.tables[spec.name]:
            agent = "lstm" if "lstm" in res.outcomes else next((k for k in res.outcomes if k != "astar"), None)
            if agent is None:
                continue
            examples = pick_examples(res, agent, cache_grids(res.problems))
            if examples:
                path = out_dir / f"examples-{spec.name}-{res.family}.png"
                plots.plot_examples(path, examples, f"{res.family}: A* (blue) and {agent} paths\n{spec.describe()}")
                files[f"examples-{spec.name}-{res.family}"] = str(path)
        points = ev.curves.get(spec.name)
        if points:
            csv = out_dir / f"curves-{spec.name}.csv"
            atomic_write_text(csv, plots.curves_csv(points, spec.name))
            files[f"curves-{spec.name}-csv"] = str(csv)
            png = out_dir / f"curves-{spec.name}.png"
            plots.plot_success_curves(png, points, f"Success rate vs maximum optimal path length ({spec.name})",
                                      spec.describe())
            files[f"curves-{spec.name}-png"] = str(png)
    metrics_path = Path(run.path) / "metrics.jsonl"
    if metrics_path.is_file():
        records = plots.read_metrics(metrics_path)
        if records:
            path = out_dir / "training.png"
            plots.plot_training_curves(path, records, f"training curves of {Path(run.path).name}")
            files["training"] = str(path)
    return files


def _print_summary(ev: Evaluation) -> None:
    for spec in ev.specs:
        for res in ev.tables[spec.name]:
            parts = []
            for name, st in res.stats.items():
                low, high = st.interval
                parts.append(f"{name} {100 * st.success_rate:.0f}% [{100 * low:.0f}-{100 * high:.0f}]")
            print(f"{spec.name:6s} {res.family:10s} ({len(res.problems)} problems): " + ", ".join(parts))
        for t in ev.curve_timings.get(spec.name, []):
            print(f"{spec.name:6s} curves, {t['agent']}: {t['problems']} problems ({', '.join(t['families'])}) in "
                  f"{t['run_s']:.2f} s (+ {t['compile_s']:.2f} s compile)")


@cli_main
def main(argv: list[str] | None = None) -> int:
    """``python -m jaxnav.evaluate``: tables, curves, pictures and report into the run folder."""
    args = build_parser().parse_args(argv)
    command = "python -m jaxnav.evaluate " + " ".join(sys.argv[1:] if argv is None else argv)
    run, agents = load_agents(args.run)
    sources = args.maps if args.maps else default_test_maps()
    families, dropped = drop_training_maps(discover_families(sources), training_scenario_files(run))
    if dropped:
        print(f"note: left out {len(dropped)} map(s) the run trained or validated on: "
              + ", ".join(_map_name_of_file(Path(p)) for p in dropped), file=sys.stderr)
    if not families:
        raise JaxnavError("every map given is one the run trained or validated on; give held-apart test maps")
    settings = EvalSettings(
        paths_per_map=args.paths_per_map, maps_per_family=args.maps_per_family, max_length=args.max_length,
        seed=args.seed, time_paths=max(args.time_paths, 1), timing_batch=args.timing_batch,
        curve_lengths=tuple(args.curve_lengths), curve_paths=args.curve_paths, piece_paths=args.piece_paths,
    )
    protocols = PROTOCOL_NAMES if args.protocol == "both" else (args.protocol,)
    ev = evaluate(agents, families, protocols, settings, curves=args.curves, pieces=args.pieces,
                  timing=args.time_paths > 0)
    run_dir = Path(args.run)
    if not args.no_plots:
        ev.files.update(write_pictures(ev, run, run_dir / "eval", ev.cache.grids))
    elif args.curves:
        from jaxnav.fileio import atomic_write_text
        from jaxnav.reporting.plots import curves_csv

        for name, points in ev.curves.items():
            if points:
                atomic_write_text(run_dir / "eval" / f"curves-{name}.csv", curves_csv(points, name))
                ev.files[f"curves-{name}-csv"] = str(run_dir / "eval" / f"curves-{name}.csv")

    md, js = write_results(run_dir, results_markdown(ev, settings, command, run_dir),
                           results_payload(ev, settings, command, run_dir))
    _print_summary(ev)
    print(f"wrote {md} and {js}" + (f" and {len(ev.files)} more files under {run_dir / 'eval'}" if ev.files else ""))
    if args.json:
        print(json.dumps(json_summary(ev), allow_nan=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
