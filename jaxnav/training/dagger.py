"""DAgger (Ross, Gordon & Bagnell 2011) after the supervised epochs: roll out, label with a teacher, aggregate.

Each round ``i`` (1-based) of ``cfg.dagger``:

1. draws ``problems`` problems (optimal length <= ``data.max_path_length``) from the TRAINING maps;
2. executes each one either by the teacher (with probability ``beta_i = beta * beta_decay ** (i - 1)``: a coin
   per PROBLEM, not per step, so the batched JAX rollout needs no teacher inside it) or by the current agent
   (:func:`jaxnav.sim.rollout.rollout` with ``record_cells``, strict protocol, budget 2x the A* steps);
3. labels every visited cell with the teacher (:func:`jaxnav.planning.teacher.teacher_labels_many`: ``field``
   = the full map's optimal move; ``dstar-lite`` = the online planner on the knowledge sensed along that very
   trajectory) and recomputes the observations along it (:func:`jaxnav.sim.sensing.observe`; the previous-move
   input is the executor's own previous move);
4. appends those steps to the aggregate (the supervised stream plus every round's steps) and trains
   ``epochs`` more epochs on it, Adam at ``learning_rate`` with a cosine decay over the round.

Teacher-executed problems use the planner's own walk (:data:`jaxnav.planning.online.PLANNERS`; ``field``: the
A* path).

``teacher: window`` is the device teacher (:mod:`jaxnav.training.device_teacher`): the free-space planner on the
agent's own knowledge window (settings ``dagger.window``) runs inside the jitted rollout beside the learner, labels
every step as it happens and, with ``mixing: step``, executes each step with probability ``beta_i`` (a coin per
step); steps 1-3 are then one device program with no host teacher. Its coins come from
``fold_in(key(dagger.seed), round)``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import numpy as np

from jaxnav.errors import JaxnavError
from jaxnav.maps.mapio import GridMap, Scenarios
from jaxnav.moves import move_of_delta
from jaxnav.sim.problems import Problems


class Steps(NamedTuple):
    """An aggregate of labelled steps (the fields :func:`jaxnav.training.trainer.make_sequences` reads)."""

    obs: np.ndarray  # f32[N, 11]
    action: np.ndarray  # i32[N]
    path_start: np.ndarray  # bool[N]


def moves_of(cells: np.ndarray) -> np.ndarray:
    """i32[T]: the move index of each step of a walk ``cells`` i32[T + 1, 2] (king moves only)."""
    d = np.diff(np.asarray(cells, np.int64), axis=0)
    if d.size and np.abs(d).max() > 1:
        raise JaxnavError("moves_of: a step of the walk is not a king move")
    k = move_of_delta(d[:, 0], d[:, 1])
    if (k < 0).any():
        raise JaxnavError("moves_of: the walk stands still")
    return k


def training_pairs(data, progress: bool = False) -> list[tuple[GridMap, Scenarios]]:
    """The (map, scenarios) pairs of the training split of ``data`` (a DataConfig), as the datasets use them
    (without the problems on water, which the simulator does not model)."""
    from jaxnav.data.streams import pick_split_maps
    from jaxnav.maps.generators import default_maps
    from jaxnav.maps.mapio import land_only, load_pair

    if data.mix is not None:
        from jaxnav.maps.mixture import mixture_maps

        files = pick_split_maps(mixture_maps(data.mix, data.mix_size, data.cache_dir, progress=progress))
    elif data.maps is None:
        files = default_maps(data.cache_dir, splits=("train", "val"), progress=progress)
    else:
        files = pick_split_maps(data.maps)
    return [(grid, land_only(grid, scen)) for grid, scen in map(load_pair, files["train"])]  # no water problems


def draw_problems(pairs, count: int, max_path_length: float, rng: np.random.Generator) -> Problems:
    """``count`` problems (family ``train``, ``map_index`` into the pairs) drawn uniformly (with replacement) from
    the pairs' problems of optimal length in (0, max_path_length], each with its A* step count."""
    from jaxnav.planning.optimal import step_counts

    pool = [(m, j) for m, (_, scen) in enumerate(pairs)
            for j in np.flatnonzero((scen.optimal > 0) & (scen.optimal <= max_path_length))]
    if not pool:
        raise JaxnavError(f"no training problem of optimal length <= {max_path_length}")
    pick = [pool[i] for i in rng.integers(0, len(pool), count)]
    index = np.array([m for m, _ in pick], np.int32)
    start = np.array([pairs[m][1].start[j] for m, j in pick], np.int32).reshape(-1, 2)
    goal = np.array([pairs[m][1].goal[j] for m, j in pick], np.int32).reshape(-1, 2)
    optimal = np.array([pairs[m][1].optimal[j] for m, j in pick], np.float64)
    line = np.array([pairs[m][1].lines[j] for m, j in pick], np.int32)
    steps = step_counts([g.blocked for g, _ in pairs], index, start, goal)
    return Problems(family="train", map_paths=tuple(str(scen.path or "") for _, scen in pairs),
                    map_names=tuple(g.name for g, _ in pairs), map_index=index, start=start, goal=goal,
                    optimal=optimal, line=line, astar_steps=np.asarray(steps, np.int32))


def walks(cells: np.ndarray, steps: np.ndarray, goal: np.ndarray) -> list[np.ndarray]:
    """The visited cells to label of each walk: ``cells[i, : steps[i] + 1]`` without a final goal cell."""
    out = []
    for i in range(len(steps)):
        c = cells[i, : int(steps[i]) + 1]
        if len(c) and (c[-1] == goal[i]).all():
            c = c[:-1]
        out.append(np.asarray(c, np.int32))
    return out


def agent_walks(model_cfg, params, pairs, problems: Problems, bank=None) -> tuple[list[np.ndarray], np.ndarray]:
    """``(walks, success bool[N])`` of the agent on ``problems`` (batched JAX rollout, strict protocol)."""
    from jaxnav.agents.networks import make_policy
    from jaxnav.sim.bank import build_bank
    from jaxnav.sim.rollout import rollout
    from jaxnav.sim.rules import Protocol

    bank = bank if bank is not None else build_bank([g for g, _ in pairs])
    batch = problems.batch_on(bank)
    res = rollout(make_policy(model_cfg), params, bank, batch, Protocol.strict(), record_cells=True, loop="stream")
    return walks(res.cells, res.steps, problems.goal), np.asarray(res.success)


def teacher_walks(teacher: str, pairs, problems: Problems, steps_list=None) -> list[np.ndarray]:
    """The teacher's own walks on ``problems`` (the online planner on its knowledge; ``field``: the A* path)."""
    from jaxnav.planning.online import run_problems
    from jaxnav.planning.optimal import solve_each
    from jaxnav.sim.rules import Protocol

    grids = [g for g, _ in pairs]
    if teacher != "field":
        res = run_problems(teacher, grids, problems.map_index, problems.start, problems.goal,
                           problems.astar_steps, Protocol.strict(), record_cells=True, steps_list=steps_list)
        return walks(res.cells, res.steps, problems.goal)
    out = []
    for res, _ in solve_each([g.blocked for g in grids], problems.map_index, problems.start, problems.goal):
        out.append(np.asarray(res.cells[:-1], np.int32))
    return out


def label_walks(teacher: str, pairs, problems: Problems, cells: list[np.ndarray], range_maps: dict,
                steps_list=None) -> Steps:
    """The labelled steps of ``cells`` (one walk per problem): observations along each walk, the teacher's labels.

    A walk is cut before its first cell without a teacher move (none happen on connected maps). ``range_maps``:
    map index -> f32[8, H, W] (filled on demand).
    """
    from jaxnav.data.streams import observe_steps
    from jaxnav.planning.teacher import teacher_labels_many
    from jaxnav.sim.sensing import initial_prev_action
    from jaxnav.sim.sensing import range_maps as ranges_of

    labels = teacher_labels_many(teacher, [g.blocked for g, _ in pairs], cells, problems.goal, problems.map_index,
                                 steps=steps_list)
    obs_parts, act_parts, start_parts, ranges_parts, pos_parts, goal_parts, prev_parts = [], [], [], [], [], [], []
    for i, (c, lab) in enumerate(zip(cells, labels)):
        bad = np.flatnonzero(lab < 0)
        n = int(bad[0]) if len(bad) else len(c)
        if n == 0:
            continue
        c, lab = c[:n], lab[:n]
        m = int(problems.map_index[i])
        if m not in range_maps:
            range_maps[m] = ranges_of(pairs[m][0].blocked)
        prev = np.empty(n, np.int32)
        prev[0] = initial_prev_action(c[0], problems.goal[i])
        prev[1:] = moves_of(c)
        ranges_parts.append(range_maps[m][:, c[:, 0], c[:, 1]].T)
        pos_parts.append(c)
        goal_parts.append(np.repeat(problems.goal[i][None], n, axis=0))
        prev_parts.append(prev)
        act_parts.append(lab.astype(np.int32))
        s = np.zeros(n, bool)
        s[0] = True
        start_parts.append(s)
    if not act_parts:
        return Steps(np.zeros((0, 11), np.float32), np.zeros(0, np.int32), np.zeros(0, bool))
    obs = observe_steps(np.concatenate(ranges_parts).astype(np.float32), np.concatenate(pos_parts),
                        np.concatenate(goal_parts).astype(np.int32), np.concatenate(prev_parts))
    del obs_parts
    return Steps(obs, np.concatenate(act_parts), np.concatenate(start_parts))


def concat(a: Steps, b: Steps) -> Steps:
    """The steps of ``a`` then ``b``."""
    return Steps(*(np.concatenate([x, y]) for x, y in zip(a, b)))


def last_paths(steps: Steps, limit: int) -> Steps:
    """The newest whole paths of ``steps`` holding at most ``limit`` steps (all of them if ``limit`` is 0)."""
    if limit <= 0 or len(steps.action) <= limit:
        return steps
    begins = np.flatnonzero(steps.path_start)
    ok = begins[begins >= len(steps.action) - limit]
    cut = int(ok[0]) if len(ok) else len(steps.action)
    return Steps(*(x[cut:] for x in steps))


def round_beta(dagger, round_number: int) -> float:
    """beta of round ``round_number`` (1-based)."""
    return float(dagger.beta) * float(dagger.beta_decay) ** (round_number - 1)


def collect_on_device(cfg, model_cfg, params, pairs, problems: Problems, round_number: int, cache: dict):
    """``(steps, info)`` of one round with the device teacher (``teacher: window``) on ``problems``."""
    from jaxnav.agents.config import is_planner
    from jaxnav.agents.networks import make_policy
    from jaxnav.sim.bank import build_bank
    from jaxnav.sim.rules import Protocol
    from jaxnav.training import device_teacher

    d = cfg.dagger
    t0 = time.perf_counter()
    if "bank" not in cache:
        cache["bank"] = build_bank([g for g, _ in pairs])
    beta = round_beta(d, round_number)
    key = jax.random.fold_in(jax.random.key(int(d.seed)), int(round_number))
    shared = is_planner(model_cfg) and model_cfg.window == d.window  # the learner's window is the teacher's
    out = device_teacher.collect(make_policy(model_cfg), params, d.window, cache["bank"],
                                 problems.batch_on(cache["bank"]), Protocol.strict(), beta, key, d.mixing,
                                 shared=shared)
    steps = Steps(*device_teacher.to_steps(out))
    executed = out.by_teacher.sum(axis=1)
    learner = executed == 0  # walks the learner executed alone (with mixing: step, those of no teacher step)
    info = {"round": round_number, "beta": beta, "mixing": d.mixing,
            "teacher_steps": int(out.by_teacher.sum()), "agent_steps": int(out.active.sum() - out.by_teacher.sum()),
            "agent_problems": int(learner.sum()),
            "agent_success": float(np.mean(out.success[learner])) if learner.any() else float("nan"),
            "mixed_success": float(np.mean(out.success)), "new_steps": int(len(steps.action)),
            "rollout_seconds": time.perf_counter() - t0, "collect_seconds": time.perf_counter() - t0}
    return steps, info


def collect(cfg, model_cfg, params, pairs, round_number: int, cache: dict) -> tuple[Steps, dict]:
    """One round's labelled steps and its numbers (agent success on the problems it executed, steps, seconds)."""
    d = cfg.dagger
    rng = np.random.default_rng((int(d.seed), int(round_number)))
    t0 = time.perf_counter()
    problems = draw_problems(pairs, d.problems, cfg.data.max_path_length, rng)
    if d.teacher == "window":
        return collect_on_device(cfg, model_cfg, params, pairs, problems, round_number, cache)
    by_teacher = rng.random(d.problems) < round_beta(d, round_number)
    if "steps_list" not in cache:
        from jaxnav.planning.online import map_steps
        from jaxnav.sim.bank import build_bank

        cache["steps_list"] = map_steps([g for g, _ in pairs])
        cache["bank"] = build_bank([g for g, _ in pairs])
        cache["range_maps"] = {}
    cells: list[np.ndarray] = [np.zeros((0, 2), np.int32)] * d.problems
    agent_success = float("nan")
    learner = np.flatnonzero(~by_teacher)
    if len(learner):
        sub = problems.take(learner)
        agent_cells, success = agent_walks(model_cfg, params, pairs, sub, cache["bank"])
        agent_success = float(np.mean(success))
        for j, i in enumerate(learner):
            cells[i] = agent_cells[j]
    t_roll = time.perf_counter() - t0
    teach = np.flatnonzero(by_teacher)
    if len(teach):
        sub = problems.take(teach)
        for j, w in zip(teach, teacher_walks(d.teacher, pairs, sub, cache["steps_list"])):
            cells[j] = w
    steps = label_walks(d.teacher, pairs, problems, cells, cache["range_maps"], cache["steps_list"])
    info = {"round": round_number, "beta": round_beta(d, round_number), "teacher_problems": int(len(teach)),
            "agent_problems": int(len(learner)), "agent_success": agent_success, "new_steps": int(len(steps.action)),
            "rollout_seconds": t_roll, "collect_seconds": time.perf_counter() - t0}
    return steps, info


def empty_steps() -> Steps:
    """No steps (the aggregate before round 1)."""
    return Steps(np.zeros((0, 11), np.float32), np.zeros(0, np.int32), np.zeros(0, bool))


def run_round(cfg, model_cfg, state, base: Steps, extra: Steps, pairs, round_number: int, train_epochs: Callable,
              log: Callable[[str], None], cache: dict):
    """Round ``round_number`` of ``cfg.dagger`` for one model: ``(state, extra, info)``, ``extra`` the DAgger steps
    aggregated so far (the supervised ``base`` not included; the newest ``dagger.max_steps`` kept)."""
    new, info = collect(cfg, model_cfg, jax.device_get(state.params), pairs, round_number, cache)
    extra = last_paths(concat(extra, new), cfg.dagger.max_steps)
    state, train_info = train_epochs(state, concat(base, extra), round_number)
    info.update(train_info, aggregate_steps=int(len(base.action) + len(extra.action)))
    if "teacher_steps" in info:  # the device teacher: executors mixed per step
        log(f"dagger round {round_number}: beta {info['beta']:.3f} ({info['mixing']} mixing), success "
            f"{info['mixed_success']:.3f} with {info['teacher_steps']} teacher-executed steps, +{info['new_steps']} "
            f"steps ({info['collect_seconds']:.1f} s), aggregate {info['aggregate_steps']}")
    else:
        log(f"dagger round {round_number}: beta {info['beta']:.3f}, agent success {info['agent_success']:.3f} on "
            f"{info['agent_problems']} problems, +{info['new_steps']} steps ({info['collect_seconds']:.1f} s), "
            f"aggregate {info['aggregate_steps']}")
    return state, extra, info


def run_rounds(cfg, model_cfg, state, base: Steps, pairs, train_epochs: Callable, log: Callable[[str], None],
               cache: dict | None = None):
    """Run every DAgger round of ``cfg.dagger`` for one model: ``(state, aggregate Steps, per-round info)``.

    ``train_epochs(state, steps, round_number) -> (state, info dict)`` trains on the aggregate (the trainer's).
    """
    cache = {} if cache is None else cache
    extra, infos = empty_steps(), []
    for r in range(1, cfg.dagger.rounds + 1):
        state, extra, info = run_round(cfg, model_cfg, state, base, extra, pairs, r, train_epochs, log, cache)
        infos.append(info)
    return state, concat(base, extra), infos


__all__ = ["Problems", "Steps", "agent_walks", "collect", "collect_on_device", "concat", "draw_problems",
           "empty_steps", "label_walks", "last_paths", "moves_of", "round_beta", "run_round", "run_rounds",
           "teacher_walks", "training_pairs", "walks"]
