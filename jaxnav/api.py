"""The front door: the few names a user needs, re-exported by ``import jaxnav``.

- :func:`make` -> ``(env, params)``: the gymnax-style environment (:mod:`jaxnav.sim.gymnax_env`);
- :func:`load_agent` -> :class:`Agent`: a trained agent from any run folder;
- :func:`problems` -> :class:`ProblemSet`: problems on one map from NumPy, A* solved on the host;
- :func:`rollout` -> :class:`Outcome` (:class:`jaxnav.sim.outcome.Outcome`, the library's one per-problem
  record): an agent (or a planner, by a name of :func:`agent_names`) on every problem at once;
- :func:`plot_paths`: the walks on the map.

Everything here is a thin layer over the library's modules; the commands (``python -m jaxnav.train`` ...) use
the same modules.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any

import numpy as np

from jaxnav.agents.registry import PlannerAgent, agent_names, build_agent
from jaxnav.errors import InputError, JaxnavError
from jaxnav.maps.mapio import GridMap
from jaxnav.sim.bank import MapBank, ScenarioBatch, build_bank
from jaxnav.sim.gymnax_env import Observation, grids_of, make, protocol_of
from jaxnav.sim.outcome import Outcome
from jaxnav.sim.policy import Policy, sampling
from jaxnav.sim.rules import Protocol, choose_action, step_budget

# ---------------------------------------------------------------------------- agents


@dataclasses.dataclass(frozen=True, eq=False)
class Agent:
    """A trained agent: its :class:`~jaxnav.sim.policy.Policy` (static) and its parameters (a pytree)."""

    name: str
    policy: Policy
    params: Any
    run: Path | None = None

    def init_carry(self):
        """The carry of one agent at the start of a path."""
        return self.policy.init_carry()

    def act(self, params, carry, obs, key, action_mask=None, move_rule: str = "masked"):
        """``(carry, action i32[])``: one step of ONE agent (vmap it). ``obs``: f32[11] or an
        :class:`~jaxnav.sim.gymnax_env.Observation`; the move is the most probable legal one (``action_mask``
        bool[8], default the observation's mask, else "range > 0") or, with ``move_rule="argmax"``, the most
        probable one."""
        if isinstance(obs, Observation):
            obs, action_mask = obs.vector, obs.action_mask if action_mask is None else action_mask
        carry, logits = self.policy.apply(params, carry, obs, key)
        legal = obs[:8] > 0 if action_mask is None else action_mask
        return carry, choose_action(logits, legal, move_rule)

    def sampling(self, temperature: float = 1.0) -> Agent:
        """This agent choosing by sampling its softmax (logits / temperature) instead of taking the argmax."""
        return dataclasses.replace(self, name=f"{self.name}-sampling", policy=sampling(self.policy, temperature))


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
    policy, params = run.agents[name]
    return Agent(name=name, policy=policy, params=params, run=run_dir)


# ---------------------------------------------------------------------------- problems


@dataclasses.dataclass(frozen=True, eq=False)
class ProblemSet:
    """Problems on maps: the maps (``grids``) and the problems as one :class:`~jaxnav.sim.bank.ScenarioBatch`
    (NumPy: ``start``, ``goal`` i32[N, 2] (row, col), ``optimal`` f32[N] (A*'s length), ``astar_steps`` i32[N]
    (A*'s moves), ``map_index`` into ``grids``). :func:`problems` admits reachable goals only."""

    grids: tuple[GridMap, ...]
    batch: ScenarioBatch

    def __len__(self) -> int:
        return len(self.batch)

    def __repr__(self) -> str:
        """One line: how many problems on which map(s), never the cells."""
        maps = ", ".join(f"{g.name!r} {g.height}x{g.width}" for g in self.grids)
        n = len(self)
        return f"ProblemSet({n} problems on {maps}; start/goal [{n}, 2], optimal/astar_steps [{n}])"

    @property
    def start(self) -> np.ndarray:
        return np.asarray(self.batch.start)

    @property
    def goal(self) -> np.ndarray:
        return np.asarray(self.batch.goal)

    @property
    def optimal(self) -> np.ndarray:
        return np.asarray(self.batch.optimal)

    @property
    def astar_steps(self) -> np.ndarray:
        return np.asarray(self.batch.astar_steps)

    def budgets(self, protocol="strict") -> np.ndarray:
        """i32[N]: each problem's step budget under ``protocol``."""
        return step_budget(protocol_of(protocol), self.astar_steps, xp=np)

    @functools.cached_property
    def bank(self) -> MapBank:
        """The maps packed for the simulator (built once)."""
        return build_bank(list(self.grids))


def _cells(value, name: str) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise InputError(f"{name}: expected (row, col) cells, shape [N, 2], got shape {list(arr.shape)}")
    if not np.issubdtype(arr.dtype, np.integer):
        raise InputError(f"{name}: cells must be integers (row, col), got dtype {arr.dtype}")
    return arr.astype(np.int32)


def problems(grid_or_map, starts, goals) -> ProblemSet:
    """Problems from ``starts[i]`` to ``goals[i]`` ((row, col) each) on one map: a NumPy bool array (True =
    blocked), a :class:`~jaxnav.maps.mapio.GridMap` or a ``.map`` file; A* solves each on the host (optimal
    length and step count: the step budgets). A one-line :class:`~jaxnav.errors.InputError` names a bad value,
    also a goal that cannot be reached from its start (no budget and no success rate would mean anything: the
    problem index, its start and goal are named)."""
    from jaxnav.planning.optimal import solve_each

    grids = grids_of(grid_or_map)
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
    optimal = np.array([res.length for res in solved], np.float32)
    unreachable = np.flatnonzero(~np.isfinite(optimal))
    if unreachable.size:
        i = int(unreachable[0])
        raise InputError(f"problem {i}: goal ({goal[i, 0]}, {goal[i, 1]}) cannot be reached from start "
                         f"({start[i, 0]}, {start[i, 1]}) on map {grid.name!r} ({unreachable.size} of {len(start)} "
                         f"problems have no path)")
    steps = np.array([len(res.actions) for res in solved], np.int32)
    batch = ScenarioBatch(map_index=np.zeros(len(start), np.int32), start=start, goal=goal, optimal=optimal,
                          astar_steps=steps)
    return ProblemSet(grids=(grid,), batch=batch)


# ---------------------------------------------------------------------------- rollout


def rollout(agent, problems: ProblemSet, protocol="strict", key=None) -> Outcome:
    """``agent`` (an :class:`Agent` or a planner's name of :func:`agent_names`: the classic planners "greedy",
    "bug2", "lrta", "dstar-lite", "replan-astar", ... on the host, or "window-field-mM-kK", the free-space planner on
    an M-cell knowledge window with K sweeps a step, batched on the device) on every problem of ``problems`` at once
    under ``protocol`` ("strict", "paper" or a :class:`~jaxnav.sim.rules.Protocol`); ``key`` seeds a sampling agent
    (one key per agent per step). The :class:`Outcome` has the walks (``cells``; :meth:`Outcome.walk` gives problem
    i's, i32[steps_i + 1, 2]) and ``optimal`` (A*'s lengths); a planner's also ``gave_up`` (counted as timeouts),
    ``seconds`` and ``trial_lengths``."""
    from jaxnav.sim.rollout import rollout as batched_rollout

    if not isinstance(problems, ProblemSet):
        raise InputError(f"rollout: problems must come from jaxnav.problems(...), got {type(problems).__name__}")
    proto = protocol_of(protocol)
    if isinstance(agent, str):
        built = build_agent(agent)
        if built is None:
            raise InputError(f"rollout: unknown planner {agent!r} (planners: {', '.join(agent_names())}; or an agent "
                             f"from jaxnav.load_agent)")
        if isinstance(built, PlannerAgent):
            from jaxnav.planning.online import run_problems

            b = problems.batch
            result = run_problems(built.name, list(problems.grids), b.map_index, b.start, b.goal, b.astar_steps,
                                  proto, record_cells=True)
            return dataclasses.replace(result, agent=built.name, optimal=problems.optimal)
        agent = Agent(name=agent, policy=built[0], params=built[1])
    if not isinstance(agent, Agent):
        raise InputError(f"rollout: agent must be a jaxnav.Agent (jaxnav.load_agent) or a planner name, got "
                         f"{type(agent).__name__}")
    result = batched_rollout(agent.policy, agent.params, problems.bank, problems.batch, proto, record_cells=True,
                             loop="stream", key=key)
    return dataclasses.replace(result, agent=agent.name, optimal=problems.optimal)


def plot_paths(grid_or_problems, problems: ProblemSet | None = None, *outcomes: Outcome, ax=None, path=None):
    """A matplotlib figure of the map with every problem's start (green) and goal (star) and each outcome's walks;
    ``plot_paths(grid, problems, outcome, ...)`` draws ``grid`` (a NumPy bool array, a GridMap or a ``.map``
    file: e.g. the true map under walks planned on another of the same size; a grid of another shape than the
    problems' map is a one-line :class:`~jaxnav.errors.InputError`), ``plot_paths(problems, outcome, ...)`` the
    problems' own map; ``path`` also saves a PNG."""
    from jaxnav.reporting.plots import plot_walks

    grid = None
    if isinstance(grid_or_problems, ProblemSet):
        if problems is not None:
            outcomes = (problems, *outcomes)
        problems = grid_or_problems
    else:
        grid = grid_or_problems
    if not isinstance(problems, ProblemSet):
        raise InputError("plot_paths: give the problems from jaxnav.problems(...)")
    own = problems.grids[0]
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


__all__ = ["Agent", "Observation", "Outcome", "ProblemSet", "Protocol", "agent_names", "load_agent", "make",
           "plot_paths", "problems", "rollout"]
