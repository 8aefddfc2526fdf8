"""The front door: the few names a user needs, re-exported by ``import jaxnav``.

- :func:`make` -> ``(env, params)``: the gymnax-style environment (:mod:`jaxnav.sim.gymnax_env`);
- :func:`load_agent` -> :class:`Agent`: a trained agent from any run folder;
- :func:`problems` -> :class:`~jaxnav.sim.problems.Problems`: problems on one map from NumPy, or a scenario file's,
  A* solved on the host;
- :func:`rollout` -> :class:`Outcome` (:class:`jaxnav.sim.outcome.Outcome`, the library's one per-problem
  record): an agent (or a planner, by a name of :func:`agent_names`) on every problem at once;
- :func:`plot_paths`: the walks on the map;
- :func:`ablation_table` -> :class:`~jaxnav.reporting.stages.Ablation`: what each training stage adds, from
  evaluated run folders on the same problems (a :class:`Stage` a row), the planners beside.

Everything here is a thin layer over the library's modules; the commands (``python -m jaxnav.train`` ...) use
the same modules.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from jaxnav.agents.registry import Agent, agent_names, build_agent
from jaxnav.errors import InputError, JaxnavError
from jaxnav.reporting.stages import Stage, ablation_table
from jaxnav.sim.gymnax_env import Observation, grids_of, make, protocol_of
from jaxnav.sim.outcome import Outcome
from jaxnav.sim.problems import Problems
from jaxnav.sim.rules import Protocol

# ---------------------------------------------------------------------------- agents (jaxnav.agents.registry.Agent)


def _run_task(run_dir: Path) -> str | None:
    import yaml

    try:
        raw = yaml.safe_load((run_dir / "config.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return None
    return raw.get("task") if isinstance(raw, dict) else None


def load_agent(run_dir, name: str | None = None) -> Agent:
    """The trained agent ``name`` of a run folder (supervised, DAgger or PPO; default: the run's first model).

    A one-line :class:`~jaxnav.errors.JaxnavError` for a missing folder, a robot run, or an unknown model.
    """
    from jaxnav.training.runs import load_run

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise JaxnavError(f"{run_dir}: no such run folder")
    if _run_task(run_dir) == "robot":
        raise JaxnavError(f"{run_dir}: a laser-scanner robot run (task: robot), not a grid agent; use "
                          f"jaxnav.robot.training.load_run")
    run = load_run(run_dir)
    if not run.agents:
        raise JaxnavError(f"{run_dir}: the run has no trained models")
    if name is None:
        name = next(iter(run.agents))
    if name not in run.agents:
        raise JaxnavError(f"{run_dir}: no model {name!r} (models: {', '.join(run.agents)})")
    return run.agents[name]


# ---------------------------------------------------------------------------- problems


def _cells(value, name: str) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise InputError(f"{name}: expected (row, col) cells, shape [N, 2], got shape {list(arr.shape)}")
    if not np.issubdtype(arr.dtype, np.integer):
        raise InputError(f"{name}: cells must be integers (row, col), got dtype {arr.dtype}")
    return arr.astype(np.int32)


def _is_scenario_files(source) -> bool:
    items = source if isinstance(source, (list, tuple)) else [source]
    return bool(items) and all(isinstance(x, (str, Path)) and str(x).endswith(".scen") for x in items)


def _scenario_problems(paths) -> Problems:
    """Every problem of the scenario files ``paths`` the simulator models (those starting or ending on a blocked
    cell or on water left out, as the evaluation does), on their maps, with A*'s step counts."""
    from jaxnav.maps.mapio import land_only, load_pair, passable_only
    from jaxnav.planning.optimal import step_counts

    paths = [Path(p) for p in (paths if isinstance(paths, (list, tuple)) else [paths])]
    pairs = [load_pair(p, keep_blocked=True) for p in paths]  # a one-line MapFormatError names a bad file or line
    scens = [land_only(g, passable_only(g, s)) for g, s in pairs]
    grids = tuple(g for g, _ in pairs)
    index = np.concatenate([np.full(len(s), i, np.int32) for i, s in enumerate(scens)])
    cat = {k: np.concatenate([getattr(s, k) for s in scens]) for k in ("start", "goal", "optimal", "lines")}
    if not len(index):
        raise InputError(f"problems: no problem on land in {', '.join(map(str, paths))}")
    steps = step_counts([g.blocked for g in grids], index, cat["start"], cat["goal"])
    if (steps < 0).any():
        i = int(np.flatnonzero(steps < 0)[0])
        raise InputError(f"{paths[index[i]]}:{int(cat['lines'][i])}: the goal cannot be reached from the start")
    family = paths[0].name.removesuffix(".map.scen") if len(paths) == 1 else "scenarios"
    return Problems(family=family, map_paths=tuple(str(p) for p in paths), map_names=tuple(g.name for g in grids),
                    map_index=index, start=cat["start"].astype(np.int32), goal=cat["goal"].astype(np.int32),
                    optimal=cat["optimal"].astype(np.float64), line=cat["lines"].astype(np.int32),
                    astar_steps=steps, grids=grids)


def problems(source, starts=None, goals=None) -> Problems:
    """Problems from ``starts[i]`` to ``goals[i]`` ((row, col) each) on one map (``source``: a NumPy bool array,
    True = blocked, a :class:`~jaxnav.maps.mapio.GridMap` or a ``.map`` file), or -- ``source`` one or several
    Moving AI ``.map.scen`` files, no starts or goals -- every problem those files list (read with their maps;
    those on blocked cells or water left out, as the evaluation does). A* solves each on the host (optimal length
    and step count: the step budgets). A one-line :class:`~jaxnav.errors.InputError` names a bad value, also a
    goal that cannot be reached from its start (no budget and no success rate would mean anything: the problem
    index, its start and goal are named)."""
    from jaxnav.planning.optimal import solve_each

    if _is_scenario_files(source):
        if starts is not None or goals is not None:
            raise InputError("problems: scenario files list their own starts and goals; give starts and goals only "
                             "with a map")
        return _scenario_problems(source)
    if starts is None or goals is None:
        raise InputError("problems: give starts and goals with a map (or .map.scen files alone)")
    grids = grids_of(source)
    if len(grids) != 1:
        raise InputError(f"problems: one map at a time, got {len(grids)}")
    grid = grids[0]
    start, goal = _cells(starts, "starts"), _cells(goals, "goals")
    if len(start) != len(goal):
        raise InputError(f"problems: {len(start)} starts but {len(goal)} goals")
    for name, cells in (("start", start), ("goal", goal)):
        for i, (r, c) in enumerate(cells):
            if not (0 <= r < grid.height and 0 <= c < grid.width):
                raise InputError(f"{name} {i} ({r}, {c}) lies outside the {grid.height}x{grid.width} map")
            if grid.blocked[r, c]:
                raise InputError(f"{name} {i} ({r}, {c}) is on a blocked cell of map {grid.name!r}")
    solved = [res for res, _ in solve_each([grid.blocked], np.zeros(len(start), np.int32), start, goal)]
    optimal = np.array([res.length for res in solved], np.float64)
    unreachable = np.flatnonzero(~np.isfinite(optimal))
    if unreachable.size:
        i = int(unreachable[0])
        raise InputError(f"problem {i}: goal ({goal[i, 0]}, {goal[i, 1]}) cannot be reached from start "
                         f"({start[i, 0]}, {start[i, 1]}) on map {grid.name!r} ({unreachable.size} of {len(start)} "
                         f"problems have no path)")
    steps = np.array([len(res.actions) for res in solved], np.int32)
    n = len(start)
    return Problems(family="custom", map_paths=("",), map_names=(grid.name,), map_index=np.zeros(n, np.int32),
                    start=start, goal=goal, optimal=optimal, line=np.arange(1, n + 1, dtype=np.int32),
                    astar_steps=steps, grids=(grid,))


def _with_maps(problems: Problems) -> Problems:
    """``problems`` holding their maps and A* step counts (read from their scenario files' maps when missing)."""
    if problems.grids is None:
        from jaxnav.maps.mapio import load_pair

        if not all(problems.map_paths):
            raise InputError(f"problems of {problems.family!r} hold no maps and name no scenario file for some")
        problems = problems.with_grids(load_pair(p, keep_blocked=True)[0] for p in problems.map_paths)
    if problems.astar_steps is None:
        from jaxnav.planning.optimal import step_counts

        problems = problems.with_astar_steps(step_counts([g.blocked for g in problems.grids], problems.map_index,
                                                         problems.start, problems.goal))
    return problems


# ---------------------------------------------------------------------------- rollout


def rollout(agent, problems: Problems, protocol="strict", key=None) -> Outcome:
    """``agent`` (an :class:`Agent` or a planner's name of :func:`agent_names`: the classic planners "greedy",
    "bug2", "lrta", "dstar-lite", "replan-astar", ... on the host, or "window-field-mM-kK", the free-space planner on
    an M-cell knowledge window with K sweeps a step, batched on the device) on every problem of ``problems`` at once
    under ``protocol`` ("strict", "paper" or a :class:`~jaxnav.sim.rules.Protocol`); ``key`` seeds a sampling agent
    (one key per agent per step). The :class:`Outcome` has the walks (``cells``; :meth:`Outcome.walk` gives problem
    i's, i32[steps_i + 1, 2]) and ``optimal`` (A*'s lengths); a planner's also ``gave_up`` (counted as timeouts),
    ``seconds`` and ``trial_lengths``."""
    from jaxnav.sim.rollout import rollout as batched_rollout

    if not isinstance(problems, Problems):
        raise InputError(f"rollout: problems must come from jaxnav.problems(...), got {type(problems).__name__}")
    problems = _with_maps(problems)
    proto = protocol_of(protocol)
    if isinstance(agent, str):
        built = build_agent(agent)
        if built is None:
            raise InputError(f"rollout: unknown planner {agent!r} (planners: {', '.join(agent_names())}; or an agent "
                             f"from jaxnav.load_agent)")
        agent = built
    if not isinstance(agent, Agent):
        raise InputError(f"rollout: agent must be a jaxnav.Agent (jaxnav.load_agent) or a planner name, got "
                         f"{type(agent).__name__}")
    if agent.on_host:
        from jaxnav.planning.online import run_problems

        b = problems.batch
        result = run_problems(agent.name, list(problems.grids), b.map_index, b.start, b.goal, b.astar_steps, proto,
                              record_cells=True)
    else:
        result = batched_rollout(agent.policy, agent.params, problems.bank, problems.batch, proto, record_cells=True,
                                 loop="stream", key=key)
    return dataclasses.replace(result, agent=agent.name, optimal=problems.optimal)


def plot_paths(grid_or_problems, problems: Problems | None = None, *outcomes: Outcome, ax=None, path=None):
    """A matplotlib figure of the map with every problem's start (green) and goal (star) and each outcome's walks;
    ``plot_paths(grid, problems, outcome, ...)`` draws ``grid`` (a NumPy bool array, a GridMap or a ``.map``
    file: e.g. the true map under walks planned on another of the same size; a grid of another shape than the
    problems' map is a one-line :class:`~jaxnav.errors.InputError`), ``plot_paths(problems, outcome, ...)`` the
    problems' own map; ``path`` also saves a PNG."""
    from jaxnav.reporting.plots import plot_walks

    grid = None
    if isinstance(grid_or_problems, Problems):
        if problems is not None:
            outcomes = (problems, *outcomes)
        problems = grid_or_problems
    else:
        grid = grid_or_problems
    if not isinstance(problems, Problems):
        raise InputError("plot_paths: give the problems from jaxnav.problems(...)")
    problems = _with_maps(problems)
    used = np.unique(problems.map_index)
    if len(used) != 1:
        raise InputError(f"plot_paths: the problems lie on {len(used)} maps; draw one map's at a time "
                         f"(problems.take(problems.map_index == i))")
    own = problems.grids[int(used[0])]
    if grid is not None:
        grids = grids_of(grid)
        if len(grids) != 1:
            raise InputError(f"plot_paths: one map to draw, got {len(grids)}")
        grid = grids[0]
        if grid.blocked.shape != own.blocked.shape:
            raise InputError(f"plot_paths: the map given is {grid.height}x{grid.width} but the problems are on the "
                             f"{own.height}x{own.width} map {own.name!r}")
    else:
        grid = own
    for o in outcomes:
        if not isinstance(o, Outcome) or len(o.success) != len(problems) or o.cells is None:
            raise InputError("plot_paths: every outcome must be a jaxnav.rollout(...) result on these problems")
    walks = [(o.agent, o.walks(), o.success) for o in outcomes]
    return plot_walks(grid.blocked, problems.start, problems.goal, walks, ax=ax, path=path)


__all__ = ["Agent", "Observation", "Outcome", "Problems", "Protocol", "Stage", "ablation_table", "agent_names",
           "load_agent", "make", "plot_paths", "problems", "rollout"]
