"""Running A* and the agents on :class:`~jaxnav.sim.problems.Problems`: the map and bank caches, the
per-problem :class:`~jaxnav.sim.outcome.Outcome` of each (with the evaluation's timing and memory figures), and the
timers (one path alone, and amortized over a big batch).

:func:`run_astar` solves the problems on the host with :func:`jaxnav.planning.optimal.solve_each`;
:func:`run_agent` rolls a trained agent out on the same problems in one batch through
:func:`jaxnav.sim.rollout.rollout` and times it; :func:`run_planner_agent` runs a classic online planner
(:data:`jaxnav.planning.online.PLANNERS`, an :class:`~jaxnav.agents.registry.Agent` on the host) on them through
:func:`jaxnav.planning.online.run_problems` (Numba on the host, threads across the cores): the same record.

In the evaluation's outcomes ``length`` is A*'s path (f64, inf where none) and ``effort`` its nodes expanded; an
online agent's effort is its steps. A planner's walks (``cells``) are recorded only on the problems drawn as
pictures (:func:`planner_cells`; the other rows -1: not recorded).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jaxnav.maps.mapio import GridMap, Scenarios, land_only, load_pair, on_blocked, passable_only
from jaxnav.sim.outcome import Outcome, pad_walks
from jaxnav.sim.problems import Problems


@dataclasses.dataclass(frozen=True)
class AStarSettings:
    """How A* is run: heuristic ``weight`` and corner rule (strict: 1, no; paper: 25, yes)."""

    weight: float = 1.0
    cut_corners: bool = False

    def describe(self) -> str:
        """A short human text."""
        corners = "corner cutting" if self.cut_corners else "no corner cutting"
        return f"A* weight {self.weight:g}, {corners}"




class MapCache:
    """Maps and scenario files read once per evaluation, by scenario path."""

    def __init__(self):
        self._pairs: dict[str, tuple[GridMap, Scenarios]] = {}
        self._scens: dict[str, Scenarios] = {}
        self._left_out: dict[str, int] = {}
        self._left_out_blocked: dict[str, tuple[int, str | None]] = {}

    def scenarios(self, paths: Sequence[str | Path]) -> list[Scenarios]:
        """The problems of the scenario files ``paths`` that the simulator models: each file's, read with its
        map, less those that start or end on a blocked cell (the earlier release lists some on trees;
        :meth:`left_out_blocked`), then less those that start or end on water (terrain the simulator does not
        model; :meth:`left_out`)."""
        out = []
        for p in paths:
            key = str(p)
            if key not in self._scens:
                self.grid(p)
                grid, scen = self._pairs[key]
                passable = passable_only(grid, scen)
                bad = np.flatnonzero(on_blocked(grid, scen))
                self._left_out_blocked[key] = (int(bad.size), f"{p}:{int(scen.lines[bad[0]])}" if bad.size else None)
                self._scens[key] = land_only(grid, passable)
                self._left_out[key] = len(passable) - len(self._scens[key])
            out.append(self._scens[key])
        return out

    def left_out(self, paths: Sequence[str | Path]) -> int:
        """How many problems of ``paths`` :meth:`scenarios` left out for water (they start or end on it)."""
        self.scenarios(paths)
        return sum(self._left_out[str(p)] for p in paths)

    def left_out_blocked(self, paths: Sequence[str | Path]) -> tuple[int, str | None]:
        """``(count, first)``: how many problems of ``paths`` :meth:`scenarios` left out because they start or end
        on a blocked cell, and the first one's ``file:line`` (None when there are none)."""
        self.scenarios(paths)
        counts = [self._left_out_blocked[str(p)] for p in paths]
        return sum(n for n, _ in counts), next((first for n, first in counts if n), None)

    def grid(self, scen_path: str | Path) -> GridMap:
        """The map beside ``scen_path``, checked against its scenarios (their map name and size; problems on
        blocked cells are kept here and left out by :meth:`scenarios`)."""
        key = str(scen_path)
        if key not in self._pairs:
            self._pairs[key] = load_pair(scen_path, keep_blocked=True)
        return self._pairs[key][0]

    def grids(self, problems: Problems) -> list[GridMap]:
        """The maps of ``problems``, in map-index order."""
        return [self.grid(p) for p in problems.map_paths]

    def sensed(self, problems: Problems) -> list[np.ndarray]:
        """The sensed moves i32[8, H, W] of the maps of ``problems`` (:func:`jaxnav.planning.online.map_steps`),
        computed once per map."""
        from jaxnav.planning.online import map_steps

        if not hasattr(self, "_sensed"):
            self._sensed: dict[str, np.ndarray] = {}
        for p in problems.map_paths:
            if p not in self._sensed:
                self._sensed[p] = map_steps([self.grid(p)])[0]
        return [self._sensed[p] for p in problems.map_paths]


def run_astar(problems: Problems, grids: Sequence[GridMap], settings: AStarSettings,
              keep_cells: bool = False) -> tuple[Outcome, np.ndarray]:
    """A* on every problem, timed one by one on the host: ``(outcome, steps i32[N])``.

    ``steps`` is the number of moves of each path found (-1 if unreachable; the outcome's steps: 0 there);
    ``keep_cells``: the outcome's ``cells`` are the paths found (no walk where none was).
    """
    from jaxnav.planning.optimal import astar, solve_each

    n = len(problems)
    length = np.full(n, np.inf)
    expanded = np.zeros(n)
    steps = np.full(n, -1, np.int32)
    seconds = np.zeros(n)
    cells: list | None = [None] * n if keep_cells else None  # i32[L_i, 2] each
    warm = np.zeros((3, 3), bool)
    astar(warm, (0, 0), (2, 2), settings.weight, settings.cut_corners)  # compile outside the clock
    solved = solve_each([g.blocked for g in grids], problems.map_index, problems.start, problems.goal,
                        settings.weight, settings.cut_corners)
    for i, (res, secs) in enumerate(solved):
        seconds[i] = secs
        length[i], expanded[i] = res.length, res.expanded
        if math.isfinite(res.length):
            steps[i] = len(res.actions)
        if cells is not None:
            cells[i] = np.asarray(res.cells, np.int32)
    ok = np.isfinite(length)
    mean_seconds = float(seconds.mean()) if n else float("nan")
    out = Outcome("astar", ok, np.zeros(n, bool), ~ok, np.maximum(steps, 0), length, effort=expanded,
                  cells=None if cells is None else pad_walks(cells), seconds=seconds, seconds_alone=mean_seconds,
                  seconds_batched=mean_seconds)
    return out, steps


def astar_steps(problems: Problems, grids: Sequence[GridMap]) -> np.ndarray:
    """i32[N]: moves of the optimal A* path of each problem (no corner cutting): the strict budget's base."""
    from jaxnav.planning.optimal import step_counts

    return step_counts([g.blocked for g in grids], problems.map_index, problems.start, problems.goal)


def scenario_batch(problems: Problems, bank, steps: np.ndarray):
    """The :class:`jaxnav.sim.bank.ScenarioBatch` of ``problems`` (maps by name in ``bank``) with the step
    budgets' base ``steps`` i32[N] (:meth:`jaxnav.sim.problems.Problems.batch_on`)."""

    return problems.with_astar_steps(steps).batch_on(bank)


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
    *batched* (exactly ``batch_rows`` paths, the family's problems repeated, streamed through the rollout's slots:
    ``loop="stream"``)."""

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
            # alone: the plain while loop (one agent a device: nothing to stream); batched: streamed
            compiled, args = lower_rollout(self.policy, self.params, self.bank, host_batch, self.protocol,
                                           max_steps=self.max_steps, loop="stream" if which == "_big" else "while")
            setattr(self, which, (compiled, args))
            _block(compiled(*args))  # a first run: allocations, caches
        else:
            compiled, args = slot
            args = args[:3] + (_device_like(args[3], host_batch), args[4])  # params, bank, key | scenarios | rows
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
        """Seconds per path amortized over ``batch_rows`` paths (``batch`` repeated), streamed."""
        if len(batch) == 0:
            return float("nan")
        return self._run("_big", batch.take(np.resize(np.arange(len(batch)), self.batch_rows))) / self.batch_rows


def timed_rollout(policy, params, bank, batch, protocol):
    """One batched rollout, compiled apart: ``(Outcome, compile seconds, run seconds)`` (across several
    processes: the gathered rollout of :func:`jaxnav.sim.rollout.rollout`, its compile time inside run seconds)."""
    import jax

    from jaxnav.sim.rollout import host_outcome, lower_rollout, rollout

    if jax.process_count() > 1:
        t0 = time.perf_counter()
        res = rollout(policy, params, bank, batch, protocol, loop="stream")
        return res, 0.0, time.perf_counter() - t0
    t0 = time.perf_counter()
    compiled, args = lower_rollout(policy, params, bank, batch, protocol, loop="stream")
    t1 = time.perf_counter()
    out = _block(compiled(*args))
    t2 = time.perf_counter()
    return host_outcome(out, len(batch), policy.name), t1 - t0, t2 - t1


def carry_bytes(policy) -> int:
    """Bytes of a policy's recurrent state (what one agent carries from step to step)."""
    import jax

    return int(sum(np.asarray(x).nbytes for x in jax.tree_util.tree_leaves(policy.init_carry())))


def rollout_success(policy, params, packed: Packed, protocol) -> list[np.ndarray]:
    """bool[N_i] per family of ``packed``: the successes of one rollout under ``protocol`` (no cells, no timing)."""
    from jaxnav.sim.rollout import rollout

    res = rollout(policy, params, packed.bank, packed.batch, protocol, loop="stream")
    return [np.asarray(res.success[rows], bool) for rows in packed.slices]


_WARM: set[str] = set()


def _warm_planner(name: str) -> None:
    """Load (or compile) planner ``name``'s Numba kernel once, outside every clock."""
    if name not in _WARM:
        from jaxnav.planning.online import run_planner

        run_planner(name, np.zeros((3, 3), bool), [[0, 0]], [[2, 2]], [4], mode="serial")
        _WARM.add(name)


def run_planner_agent(name: str, parts: Sequence[Problems], cache: MapCache, budget_steps: Sequence[np.ndarray],
                      protocol, workers: int | None = None) -> list[Outcome]:
    """Planner ``name`` on every family of ``parts`` (``budget_steps[i]``: i32[N_i] A* step counts, the budget's
    base), on a thread pool; one :class:`~jaxnav.sim.outcome.Outcome` per family (no walks). Time alone: the mean
    wall time of one problem on its thread; batched: the family's wall time over its problems; per step: all
    problems' time over all their moves; memory: :func:`jaxnav.planning.online.memory_per_agent` on the family's
    largest map."""
    from jaxnav.planning.online import memory_per_agent, run_problems

    _warm_planner(name)
    out = []
    for part, steps in zip(parts, budget_steps):
        grids = cache.grids(part)
        sensed = cache.sensed(part)  # the maps' ranges, computed once, outside the clock
        t0 = time.perf_counter()
        res = run_problems(name, grids, part.map_index, part.start, part.goal, steps, protocol,
                           workers=workers, steps_list=sensed)
        wall = time.perf_counter() - t0
        n = len(part)
        moves = int(res.steps.sum())
        out.append(dataclasses.replace(
            res, agent=name,
            seconds_alone=float(np.nanmean(res.seconds)) if n else math.nan,
            seconds_batched=wall / n if n else math.nan,
            seconds_per_step=float(np.nansum(res.seconds)) / moves if moves else math.nan,
            memory_bytes=float(max((memory_per_agent(name, *g.blocked.shape) for g in grids), default=0)),
        ))
    return out


def planner_cells(name: str, part: Problems, cache: MapCache, budget_steps: np.ndarray, protocol,
                  rows: Sequence[int]) -> np.ndarray | None:
    """Planner ``name``'s walks on the problems ``rows`` of ``part`` (rerun with cells recorded, only those) as an
    :attr:`~jaxnav.sim.outcome.Outcome.cells` array i32[N, T + 1, 2] of the N problems, the other rows -1 (not
    recorded); None when ``rows`` is empty."""
    from jaxnav.planning.online import run_problems

    rows = np.asarray(sorted(set(int(r) for r in rows)), np.int64)
    if rows.size == 0:
        return None
    sub = part.take(rows)
    res = run_problems(name, cache.grids(sub), sub.map_index, sub.start, sub.goal, np.asarray(budget_steps)[rows],
                       protocol, record_cells=True, steps_list=cache.sensed(sub))
    cells = np.full((len(part),) + res.cells.shape[1:], -1, np.int32)
    cells[rows] = res.cells
    return cells


def run_agent(agent, packed: Packed, protocol, timing: tuple[int, int] | None = (50, 2048),
              record_cells: bool = True) -> list[Outcome]:
    """Roll ``agent`` (an :class:`~jaxnav.agents.registry.Agent` with a policy) out on every family of ``packed``
    in one batch (cells recorded), and time it per family alone and amortized; one
    :class:`~jaxnav.sim.outcome.Outcome` per family.

    ``timing``: (problems timed alone per family, batch size of the amortized time), or None.
    """
    from jaxnav.sim.rollout import loop_length, rollout

    name, policy, params = agent.name, agent.policy, agent.params
    res = rollout(policy, params, packed.bank, packed.batch, protocol, record_cells=record_cells, loop="stream")
    timer = None
    if timing is not None:
        timer = AgentTimer(policy, params, packed.bank, protocol, loop_length(protocol, packed.batch), timing[1])
    out = []
    memory = carry_bytes(policy)
    for i, rows in enumerate(packed.slices):
        alone = batched = float("nan")
        if timer is not None:
            fam_batch = packed.part_batch(i)
            alone, batched = timer.alone(fam_batch, timing[0]), timer.batched(fam_batch)
        part = res.take(rows)
        out.append(dataclasses.replace(
            part, agent=name,
            length=np.asarray(part.length, np.float64),
            seconds_alone=alone,
            seconds_batched=batched,
            seconds_per_step=alone / max(float(np.mean(part.steps)), 1.0) if rows.stop > rows.start
            else math.nan,
            memory_bytes=float(memory),
        ))
    return out
