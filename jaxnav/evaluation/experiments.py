"""The paper's online tests (Tables IV-VI, Figures 8-9): protocols, tables, pieces, curves, the whole evaluation.

Pipeline, one function each:

1. :mod:`jaxnav.evaluation.problems` groups scenario files into families and samples the problems of a
   protocol's :class:`~jaxnav.evaluation.problems.SamplingRule`;
2. :mod:`jaxnav.evaluation.solvers` solves them with A* on the host and rolls every trained agent out on the
   same problems in one batch, timing one path alone and a big batch;
3. :func:`evaluate_protocol` makes the rows of the tables, :func:`protocol_pieces` the "what moves the
   numbers" rows, :func:`success_curves` the success-vs-length curves, :func:`evaluate` all of them;
4. :mod:`jaxnav.reporting.tables` writes ``results.md`` and ``results.json``, :func:`write_pictures` the
   curves (CSV + PNG) and example pictures (the command: :mod:`jaxnav.evaluate`).

The protocols are a registry (:data:`PROTOCOLS`, name -> factory); see ``docs/protocols.md``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from jaxnav.agents.registry import WINDOW_FIELD_NAME, Agent, build_agent, planner_names
from jaxnav.errors import ConfigError, JaxnavError
from jaxnav.evaluation.problems import (
    SamplingRule,
    discover_families,
    paper_sampling,
    sample_nested,
    sample_pooled,
    sample_problems,
    select_maps,
    strict_sampling,
)
from jaxnav.evaluation.solvers import (
    AStarSettings,
    BankCache,
    MapCache,
    Packed,
    astar_steps,
    pack_families,
    planner_cells,
    rollout_success,
    run_agent,
    run_astar,
    run_planner_agent,
    timed_rollout,
)
from jaxnav.maps.mapio import GridMap
from jaxnav.progress import progress_bar
from jaxnav.reporting.stats import AgentStats, outcome_stats, solved_length_stats, wilson_interval
from jaxnav.sim.outcome import Outcome
from jaxnav.sim.problems import Problems
from jaxnav.sim.rules import describe_protocol, short_protocol

# --------------------------------------------------------------------------------------
# 4. Protocols, tables, pieces, curves

@dataclasses.dataclass(frozen=True)
class ProtocolSpec:
    """Everything a protocol fixes: the simulator's rules, the sampling, A*'s settings and
    which problems the averages cover (``all``, or ``solved``: the agent's own successes)."""

    name: str
    protocol: object  # jaxnav.sim.rules.Protocol
    sampling: SamplingRule
    astar: AStarSettings
    average_over: str

    def describe(self) -> str:
        """The protocol, move rule and step budget in words (stated on every table and plot)."""
        return describe_protocol(self.protocol) + f"; {self.astar.describe()}; averages over {self._averages()}"

    def _averages(self) -> str:
        return "all problems" if self.average_over == "all" else "the problems each agent solved (the paper's way)"


def _strict(max_length: float) -> ProtocolSpec:
    from jaxnav.sim.rules import Protocol

    return ProtocolSpec("strict", Protocol.strict(), strict_sampling(max_length), AStarSettings(1.0, False), "all")


def _paper(max_length: float) -> ProtocolSpec:
    from jaxnav.sim.rules import Protocol

    return ProtocolSpec("paper", Protocol.paper(), paper_sampling(max_length), AStarSettings(25.0, True), "solved")


PROTOCOLS: dict[str, Callable[[float], ProtocolSpec]] = {"strict": _strict, "paper": _paper}  # name -> factory
PROTOCOL_NAMES = tuple(PROTOCOLS)


def protocol_spec(name: str, max_length: float = 300.0) -> ProtocolSpec:
    """The registered protocol ``name`` (``strict``, ``paper``) with length limit ``max_length``."""
    if name not in PROTOCOLS:
        raise ConfigError(f"protocol {name!r} is not one of {', '.join(PROTOCOL_NAMES)}")
    return PROTOCOLS[name](max_length)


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
    planner_curve_paths: int = 200  # problems per curve point of a classic planner (at most; D* Lite: ~0.1 s each)
    piece_paths: int = 1000  # problems per protocol-piece measurement (at most)
    generous_factor: float = 10.0  # the second, generous budget (times the A* steps; strict protocol; 0: none)
    split: str = "all"  # which part of the dev / test split the families' maps are (a record, written to
    # results.json; the caller splits the maps first: jaxnav.evaluation.problems.split_families)


@dataclasses.dataclass(frozen=True, eq=False)
class FamilyResult:
    """The table of one family under one protocol, with its per-problem outcomes."""

    family: str
    problems: Problems
    maps: tuple[int, ...]  # the selected scenario files (indices into the family's list)
    outcomes: dict[str, Outcome]  # "astar" and every agent
    stats: dict[str, AgentStats]  # the table rows (and the JSON), same keys
    astar_on_solved: dict[str, AgentStats]  # A* averaged over each agent's solved problems
    lead: str | None = None  # the agent whose successes and failures the pictures show (the others beside it)


def _stats(out: Outcome, average_over: str, mask=None, reference=None):
    """The table row of ``out``; ``reference``: f64[N] A*'s lengths on the same problems (the solved ratio)."""
    if average_over == "solved" and mask is None:
        mask = out.success
    return outcome_stats(out.agent, out.success, out.collision, out.timeout, out.length, out.effort,
                         out.seconds_alone, out.seconds_batched, average_over=mask,
                         averaged_over="all" if mask is None else "solved", reference_length=reference,
                         generous=out.generous, generous_factor=out.generous_factor,
                         seconds_per_step=out.seconds_per_step, memory_bytes=out.memory_bytes)


DEFAULT_PLANNERS = ("greedy", "bug2", "lrta", "dstar-lite")  # in the default agent set, beside the run's models


def run_windows(run) -> dict[str, object]:
    """``{name: WindowConfig}``: the run's own knowledge windows with a learned cost map (its planner models' and
    its device teacher's), by their planner's name ``window-field-mM-kK-costed``
    (:func:`jaxnav.agents.field.field_name`)."""
    from jaxnav.agents.field import field_name

    windows = [m.window for m in run.config.models if m.kind.startswith("planner-")]
    if run.config.dagger.rounds and run.config.dagger.teacher == "window":
        windows.append(run.config.dagger.window)
    return {field_name(w): w for w in windows if w.unknown_cost}


def select_agents(models: Mapping[str, Agent], names: Sequence[str] | None = None,
                  windows: Mapping[str, object] | None = None) -> dict[str, Agent]:
    """``{name: Agent}``: the run's ``models`` and planners named in ``names``
    (default: every model plus :data:`DEFAULT_PLANNERS`; a classic planner or ``window-field-mM-kK``: the agent of
    :func:`jaxnav.agents.registry.build_agent`; a name of ``windows`` (:func:`run_windows`): the planner on that
    window, its cost map included); ``astar`` is always the reference and may be named; an unknown name is a
    one-line :class:`ConfigError`."""
    windows = dict(windows or {})
    planners = planner_names()
    if names is None:
        names = list(models) + list(DEFAULT_PLANNERS)
    out: dict[str, Agent] = {}
    for name in names:
        if name == "astar":
            continue
        if name in models:
            out[name] = models[name]
        elif name in planners:
            out[name] = build_agent(name)
        elif name in windows:
            from jaxnav.agents.field import field_policy

            out[name] = Agent(name, field_policy(windows[name]), {})
        elif (agent := build_agent(name)) is not None:
            out[name] = agent
        else:
            known = ", ".join(["astar", *models, *planners, *windows, WINDOW_FIELD_NAME])
            raise ConfigError(f"unknown agent {name!r} in --agents: choose from {known}")
    return out


def models_only(agents: Mapping[str, Agent]) -> dict[str, Agent]:
    """The agents stepped on the device among ``agents`` (trained models and device planners; the protocol pieces
    measure only those)."""
    return {k: v for k, v in agents.items() if not v.on_host}


def example_rows(out: Outcome, successes: int = 2, failures: int = 4) -> list[int]:
    """The problems drawn as pictures for ``out``: its first ``successes`` solved and ``failures`` failed ones."""
    return [int(i) for i in np.flatnonzero(out.success)[:successes]] + \
        [int(i) for i in np.flatnonzero(~out.success)[:failures]]


def _generous(spec: ProtocolSpec, factor: float):
    """The strict protocol with a ``factor`` x A* steps budget, or None (another protocol, or no factor)."""
    if spec.name != "strict" or not factor or spec.protocol.budget_factor is None:
        return None
    return dataclasses.replace(spec.protocol, name=f"{spec.protocol.name}-{factor:g}x", budget_factor=float(factor))


def evaluate_protocol(spec: ProtocolSpec, families: Mapping[str, Sequence[Path]], agents: Mapping[str, Agent],
                      settings: EvalSettings, banks: BankCache, timing: bool = True) -> list[FamilyResult]:
    """The tables of one protocol: A* and every agent on the same sampled problems of each
    family; all families' problems go through each agent as one batch."""
    cache = banks.cache
    parts, selected, astar_outs, budget_steps = [], [], [], []
    optimal_astar = spec.astar.weight == 1.0 and not spec.astar.cut_corners
    for family in progress_bar(list(families), desc=f"{spec.name}: A*", enabled=None, leave=False):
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
    models = models_only(agents)
    packed = pack_families(parts, budget_steps, banks) if models else None
    generous = _generous(spec, settings.generous_factor)
    per_agent = {}
    bar = progress_bar(list(agents.items()), desc=f"{spec.name}: agents", enabled=None, leave=False)
    for name, agent in bar:
        if agent.on_host:
            outs = run_planner_agent(name, parts, cache, budget_steps, spec.protocol)
            more = (None if generous is None else
                    [o.success for o in run_planner_agent(name, parts, cache, budget_steps, generous)])
        else:
            agent = dataclasses.replace(agent, name=name)
            outs = run_agent(agent, packed, spec.protocol,
                             timing=(settings.time_paths, settings.timing_batch)
                             if timing and settings.time_paths else None)
            more = None if generous is None else rollout_success(agent.policy, agent.params, packed, generous)
        if more is not None:
            outs = [dataclasses.replace(o, generous=g, generous_factor=float(settings.generous_factor))
                    for o, g in zip(outs, more)]
        per_agent[name] = outs
    # the pictures' problems (the first model's picks): planners' cells recorded on those only
    lead = "lstm" if "lstm" in models else next(iter(models), next(iter(agents), None))
    for i in range(len(parts)):
        rows = example_rows(per_agent[lead][i] if lead is not None else astar_outs[i])
        for name, agent in agents.items():
            if agent.on_host:
                cells = planner_cells(name, parts[i], cache, budget_steps[i], spec.protocol, rows)
                per_agent[name][i] = dataclasses.replace(per_agent[name][i], cells=cells)
    results = []
    for i, family in enumerate(families):
        outcomes = {"astar": astar_outs[i], **{name: outs[i] for name, outs in per_agent.items()}}
        ref = astar_outs[i].length
        stats = {"astar": _stats(astar_outs[i], "all", reference=ref)}
        stats.update({name: _stats(outcomes[name], spec.average_over, reference=ref) for name in agents})
        on_solved = {name: _stats(astar_outs[i], "solved", outcomes[name].success, reference=ref) for name in agents}
        results.append(FamilyResult(family, parts[i], selected[i], outcomes, stats, on_solved, lead))
    return results


def piece_variants(max_length: float):
    """The protocol pieces, one at a time: ``[(variant label, env Protocol, SamplingRule)]``,
    from ``strict`` towards ``paper`` and back."""
    from jaxnav.sim.rules import Protocol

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
        ("paper - 1000 steps (2x A* steps)",
         r(paper, name="paper-budget", budget_steps=None, budget_factor=2.0), p_rule),
        ("paper with legal-move masking", r(paper, name="paper-masked", move_rule="masked"), p_rule),
        ("paper with strict sampling", paper, s_rule),
    ]


def _family_scens(cache: MapCache, families: Mapping[str, Sequence[Path]], maps: Mapping[str, Sequence[int]]):
    """``{family: the selected Scenarios}``."""
    return {f: [cache.scenarios(families[f])[i] for i in maps[f]] for f in families}


def protocol_pieces(families: Mapping[str, Sequence[Path]], maps: Mapping[str, Sequence[int]],
                    agents: Mapping[str, Agent], settings: EvalSettings, banks: BankCache,
                    variants: Sequence[tuple] | None = None) -> list[dict]:
    """What moves the numbers: every agent under each protocol of ``variants`` (default
    :func:`piece_variants`), on the same pooled problems per sampling rule (up to
    ``piece_paths`` per family from its ``maps``). Rows: family, agent, variant, stats,
    settings, timings."""
    cache = banks.cache
    agents = models_only(agents)
    variants = piece_variants(settings.max_length) if variants is None else variants
    scens = _family_scens(cache, families, maps)
    pools: dict[SamplingRule, Packed | None] = {}
    rows = []
    for label, protocol, rule in progress_bar(list(variants), desc="protocol pieces", enabled=None, leave=False):
        if rule not in pools:
            parts = [sample_pooled(f, scens[f], rule, settings.piece_paths, settings.seed) for f in families]
            parts = [p for p in parts if len(p)]
            pools[rule] = None if not parts else pack_families(
                parts, [astar_steps(p, cache.grids(p)) for p in parts], banks)
        packed = pools[rule]
        if packed is None:
            continue
        for name, agent in agents.items():
            res, compile_s, run_s = timed_rollout(agent.policy, agent.params, packed.bank, packed.batch, protocol)
            for part, sl in zip(packed.parts, packed.slices):
                out = dataclasses.replace(res.take(sl), agent=name, seconds_batched=run_s / len(packed.batch))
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
                   agents: Mapping[str, Agent], settings: EvalSettings, banks: BankCache) -> tuple[list, list[dict]]:
    """Success rate vs maximum optimal path length (Figures 8, 9) for every agent and family:
    ``(curve points, timings)``; each point from up to ``curve_paths`` problems (a planner: up to
    ``planner_curve_paths``, the first ones of the same nested draw), all families and limits in one batch per
    agent."""
    from jaxnav.reporting.plots import CurvePoint

    cache = banks.cache
    scens = _family_scens(cache, families, maps)
    limits = [float(x) for x in settings.curve_lengths]
    absolute = spec.protocol.budget_steps is not None

    def draw(count: int):
        parts, indices = [], []
        for f in families:
            problems, index = sample_nested(f, scens[f], spec.sampling, limits, count, settings.seed)
            if len(problems):
                parts.append(problems)
                indices.append(index)
        steps = [np.zeros(len(p), np.int32) if absolute else astar_steps(p, cache.grids(p)) for p in parts]
        return parts, indices, steps

    parts, indices, steps = draw(settings.curve_paths)
    if not parts:
        return [], []
    few = settings.planner_curve_paths
    planner_draw = (parts, indices, steps) if few >= settings.curve_paths else None
    packed = pack_families(parts, steps, banks) if models_only(agents) else None
    points, timings = [], []
    for name, agent in agents.items():
        if agent.on_host:
            planner_draw = planner_draw or draw(few)
            t0 = time.perf_counter()
            outs = run_planner_agent(name, planner_draw[0], cache, planner_draw[2], spec.protocol)
            run_s, compile_s = time.perf_counter() - t0, 0.0
            per_part = [(o.success, o.length) for o in outs]
            n_all = sum(len(p) for p in planner_draw[0])
        else:
            res, compile_s, run_s = timed_rollout(agent.policy, agent.params, packed.bank, packed.batch, spec.protocol)
            per_part = [(res.success[sl], np.asarray(res.length[sl], np.float64)) for sl in packed.slices]
            n_all = len(packed.batch)
        timings.append({"agent": name, "problems": n_all, "compile_s": compile_s, "run_s": run_s,
                        "families": [p.family for p in parts]})
        mine = zip(planner_draw[0], per_part, planner_draw[1]) if agent.on_host else zip(parts, per_part, indices)
        for part, (success, length), index in mine:
            success = np.asarray(success, bool)
            for limit in limits:
                idx = index[limit]
                if idx.size:
                    k, n = int(success[idx].sum()), int(idx.size)
                    _, _, r_mean, r_median = solved_length_stats(success[idx], length[idx], part.optimal[idx])
                    points.append(CurvePoint(part.family, name, limit, n, k, *wilson_interval(k, n),
                                             solved_ratio_mean=r_mean, solved_ratio_median=r_median))
    return points, timings


# --------------------------------------------------------------------------------------
# 5. Pictures, the run folder and the whole evaluation

def pick_examples(result: FamilyResult, agent: str, grids: Sequence[GridMap], successes: int = 2,
                  failures: int = 4) -> list:
    """Up to ``successes`` solved and ``failures`` failed problems of ``agent``, as pictures."""
    from jaxnav.reporting.plots import PathExample

    out = result.outcomes[agent]
    astar_out = result.outcomes["astar"]
    if out.cells is None:
        return []
    no_walk = np.zeros((0, 2), np.int32)
    examples = []
    for i in example_rows(out, successes, failures):
        kind = "success" if out.success[i] else "collision" if out.collision[i] else "timeout"
        p = result.problems
        name = p.map_names[int(p.map_index[i])]
        examples.append(PathExample(
            title=f"{name} line {int(p.line[i])}: {kind}\noptimal {p.optimal[i]:.1f}, "
                  f"{agent} {int(out.effort[i])} steps",
            blocked=grids[int(p.map_index[i])].blocked,
            start=tuple(int(v) for v in p.start[i]), goal=tuple(int(v) for v in p.goal[i]),
            astar_cells=_drawn(astar_out, i, no_walk),
            agent_cells=_drawn(out, i), outcome=kind, agent=agent,
            others=tuple((name, _drawn(o, i), _kind(o, i)) for name, o in result.outcomes.items()
                         if name not in ("astar", agent) and o.walk(i) is not None),
        ))
    return examples


def _drawn(out: Outcome, i: int, missing=None):
    """Problem ``i``'s walk of ``out`` as drawn: its cells with repeats (a final collision) dropped, or ``missing``
    (not recorded)."""
    path = out.walk(i)
    if path is None:
        return missing
    path = np.asarray(path, np.int32)
    if len(path) > 1:
        path = path[np.concatenate([[True], np.any(path[1:] != path[:-1], axis=1)])]
    return path


def _kind(out: Outcome, i: int) -> str:
    return "success" if out.success[i] else "collision" if out.collision[i] else "timeout"


def default_test_maps(progress: bool = True) -> list[Path]:
    """The scenario files of the generated test maps (maze-8, random-25), never the training maps."""
    from jaxnav.maps.generators import default_maps

    return list(default_maps(splits=("test",), progress=progress)["test"])


def load_agents(run_dir: str | Path):
    """``(run, {name: Agent})`` of a finished run folder (one-line error when it is not one)."""
    from jaxnav.training.runs import load_run

    run_dir = Path(run_dir)
    run = load_run(run_dir)  # a one-line error when it is not a run folder
    if not run.agents:
        raise JaxnavError(f"{run_dir}: the run has no trained models")
    return run, dict(run.agents)


SAFETY_MODES = ("as-trained", "on", "off", "both")


def with_safety(run, models: Mapping[str, Agent], mode: str = "as-trained") -> dict[str, Agent]:
    """``models`` (:func:`load_agents`'s) with each model's own safety (``ModelConfig.safe_moves``:
    :func:`jaxnav.sim.policy.safe`) as ``mode`` says: ``as-trained`` (the run's config), ``on``, ``off``, or ``both``
    (the model as trained beside its twin with the flag flipped). A model whose flag the evaluation changed is named
    ``KEY-safe`` or ``KEY-unsafe``; the weights are the run's either way (the flag changes no trained weight)."""
    if mode not in SAFETY_MODES:
        raise ConfigError(f"safety mode {mode!r} is not one of {', '.join(SAFETY_MODES)}")
    if mode == "as-trained":
        return dict(models)
    from jaxnav.agents.networks import make_policy

    out: dict[str, Agent] = {}
    for cfg in run.config.models:
        key, agent = cfg.model_key, models[cfg.model_key]
        flags = {"on": (True,), "off": (False,), "both": (cfg.safe_moves, not cfg.safe_moves)}[mode]
        for flag in flags:
            if flag == cfg.safe_moves:
                out[key] = agent
            else:
                name = f"{key}-{'safe' if flag else 'unsafe'}"
                out[name] = dataclasses.replace(
                    agent, name=name, policy=make_policy(dataclasses.replace(cfg, safe_moves=flag, name=name)))
    return out


def with_safety_names(names: Sequence[str] | None, models: Mapping[str, Agent]) -> list[str] | None:
    """``names`` (``--agents``) with each model name replaced by its keys in ``models`` (:func:`with_safety`'s):
    ``lstm`` stands for ``lstm`` and ``lstm-safe`` under ``both``, for ``lstm-safe`` alone under ``on``."""
    if names is None:
        return None
    out: list[str] = []
    for name in names:
        out += [k for k in (name, f"{name}-safe", f"{name}-unsafe") if k in models] or [name]
    return out


def training_scenario_files(run) -> set[Path]:
    """The resolved ``.map.scen`` paths a run trained and validated on (without generating anything)."""
    data = run.config.data
    try:
        if data.maps is not None or getattr(data, "mix", None) is not None:
            from jaxnav.data.streams import pick_split_maps
            from jaxnav.maps.mixture import mixture_folder

            folder = data.maps if data.maps is not None else mixture_folder(data.mix, data.mix_size, data.cache_dir)
            splits = pick_split_maps(folder)
            return {Path(p).resolve() for paths in splits.values() for p in paths}
        from jaxnav.maps.generators import DEFAULT_SPLITS, default_maps_folder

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
    left_out: dict[str, int] = dataclasses.field(default_factory=dict)  # family -> problems on water, not run
    # family -> (problems on a blocked cell, not run; the first one's file:line or None)
    left_out_blocked: dict[str, tuple[int, str | None]] = dataclasses.field(default_factory=dict)

    def left_out_note(self) -> str | None:
        """The one line that says how many problems were left out for their terrain, or None (none were)."""
        counts = {f: n for f, n in self.left_out.items() if n}
        blocked = {f: (n, first) for f, (n, first) in self.left_out_blocked.items() if n}
        parts = []
        if counts:
            parts.append(f"left out {sum(counts.values())} problems that start or end on water (terrain the "
                         "simulator does not model): " + ", ".join(f"{f} {n}" for f, n in counts.items()))
        if blocked:
            parts.append(f"left out {sum(n for n, _ in blocked.values())} problems that start or end on a blocked "
                         "cell (@, O or T; the earlier release lists some on trees): "
                         + ", ".join(f"{f} {n} (first {first})" for f, (n, first) in blocked.items()))
        return "; ".join(parts) if parts else None


def evaluate(agents: Mapping[str, Agent], families: Mapping[str, Sequence[Path]], protocols: Sequence[str],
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
    left_out = {family: cache.left_out(paths) for family, paths in families.items()}
    blocked = {family: cache.left_out_blocked(paths) for family, paths in families.items()}
    return Evaluation(specs, tables, piece_rows, curve_points, curve_timings, {}, cache, left_out, blocked)


def quick_evaluate(run_dir: str | Path, maps: Sequence[str | Path] | None = None, progress: bool = True) -> str:
    """A short online check after training (``python -m jaxnav.train`` calls it): the strict
    tables on the generated test maps (or ``maps``), no timing, nothing written; returns text.
    ``progress=False`` hides the bar of a first-time test-map generation (``--quiet``)."""
    _, agents = load_agents(run_dir)
    families = discover_families(maps if maps else default_test_maps(progress=progress))
    # no timing and no 10x rerun: this check prints only the 2x strict success
    ev = evaluate(agents, families, ["strict"], EvalSettings(time_paths=0, generous_factor=0), timing=False)
    lines = ["online check (strict protocol, 5 paths from each of up to 10 test maps per family):"]
    if ev.left_out_note():
        lines.append(f"  {ev.left_out_note()}")
    for res in ev.tables["strict"]:
        parts = [f"{name} {100 * st.success_rate:.0f}% [{100 * st.interval[0]:.0f}-{100 * st.interval[1]:.0f}]"
                 for name, st in res.stats.items()]
        lines.append(f"  {res.family} ({len(res.problems)} problems): " + ", ".join(parts))
    lines.append(f"full report: python -m jaxnav.evaluate --run {run_dir} --protocol both --curves")
    return "\n".join(lines)


def write_curves_csv(ev: Evaluation, out_dir: Path) -> dict[str, str]:
    """Each protocol's curve points as ``out_dir/curves-NAME.csv``; ``{role: path}``."""
    from jaxnav.fileio import atomic_write_text
    from jaxnav.reporting.plots import curves_csv

    files = {}
    for name, points in ev.curves.items():
        if points:
            atomic_write_text(out_dir / f"curves-{name}.csv", curves_csv(points, name))
            files[f"curves-{name}-csv"] = str(out_dir / f"curves-{name}.csv")
    return files


def write_pictures(ev: Evaluation, run, out_dir: Path, cache_grids) -> dict[str, str]:
    """Example maps, curves (CSV + PNG) and training curves into ``out_dir``; ``{role: path}``."""
    from jaxnav.reporting import plots
    from jaxnav.training.runs import read_metrics

    files = write_curves_csv(ev, out_dir)
    for spec in ev.specs:
        for res in ev.tables[spec.name]:
            agent = res.lead
            if agent is None:
                continue
            examples = pick_examples(res, agent, cache_grids(res.problems))
            if examples:
                path = out_dir / f"examples-{spec.name}-{res.family}.png"
                others = sorted({name for e in examples for name, _, _ in e.others})
                who = ", ".join([agent] + others)
                plots.plot_examples(path, examples, f"{res.family}: A* (blue) and {who} paths\n{spec.describe()}")
                files[f"examples-{spec.name}-{res.family}"] = str(path)
        points = ev.curves.get(spec.name)
        if points:
            png = out_dir / f"curves-{spec.name}.png"
            plots.plot_success_curves(png, points, f"Success rate vs maximum optimal path length ({spec.name})",
                                      spec.describe())
            files[f"curves-{spec.name}-png"] = str(png)
    metrics_path = Path(run.path) / "metrics.jsonl"
    if metrics_path.is_file():
        records = read_metrics(metrics_path)
        if records:
            path = out_dir / "training.png"
            plots.plot_training_curves(path, records, f"training curves of {Path(run.path).name}")
            files["training"] = str(path)
    return files

