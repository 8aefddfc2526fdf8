"""The online planners on hand-made maps with known answers, D* Lite against its A* twin, LRTA*'s promise,
and the batch runner against one problem at a time."""

from __future__ import annotations

import numpy as np
import pytest

from jaxnav.errors import JaxnavError
from jaxnav.maps.mapio import GridMap
from jaxnav.moves import DCOL, DROW
from jaxnav.planning.knowledge import new_knowledge, sense
from jaxnav.planning.online import (
    PLANNERS,
    memory_per_agent,
    run_planner,
    run_problems,
)
from jaxnav.planning.optimal import astar, distance_field
from jaxnav.planning.planners import lrta_table
from jaxnav.sim.rules import Protocol
from jaxnav.sim.sensing import legal_moves_map, range_maps, range_steps


def grid(rows):
    return np.array([[ch == "@" for ch in row] for row in rows])


# The start sits in the mouth of a U whose bottom hides the goal: moving nearer the goal leads into the U.
U_TRAP = grid([
    "............",
    "............",
    "...@@@@@@...",
    "........@...",
    "..S.....@.G.",
    "........@...",
    "...@@@@@@...",
    "............",
    "............",
])
U_START, U_GOAL = (4, 2), (4, 10)


def _check_path(blocked, res, i, start, goal):
    """The recorded cells are a legal walk from the start (no corner cutting) of the reported length."""
    cells = res.cells[i, : res.steps[i] + 1]
    assert tuple(cells[0]) == tuple(start)
    legal = legal_moves_map(blocked)
    length = 0.0
    for a, b in zip(cells[:-1], cells[1:]):
        d = b - a
        k = [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)].index(tuple(d))
        assert legal[k, a[0], a[1]]
        length += np.sqrt(2) if k % 2 else 1.0
    assert np.isclose(length, res.length[i])
    if res.success[i]:
        assert tuple(cells[-1]) == tuple(goal)
    assert np.all(res.cells[i, res.steps[i]:] == cells[-1])


def test_u_trap_greedy_loops_the_others_arrive():
    for name in PLANNERS:
        res = run_planner(name, U_TRAP, [U_START], [U_GOAL], [200], record_cells=True)
        _check_path(U_TRAP, res, 0, U_START, U_GOAL)
        if name == "greedy":
            assert res.timeout[0] and res.steps[0] == 200
            assert len({tuple(c) for c in res.cells[0, 100:]}) <= 2  # it oscillates
        else:
            assert res.success[0], name
            assert not res.collision[0] and not res.gave_up[0]


def test_corridor_all_succeed_optimally():
    blocked = grid(["@@@@@@@@", "S......G", "@@@@@@@@"])
    for name in PLANNERS:
        res = run_planner(name, blocked, [(1, 0)], [(1, 7)], [14])
        assert res.success[0] and res.steps[0] == 7 and np.isclose(res.length[0], 7.0), name


def test_sealed_goal_every_agent_fails_cleanly():
    blocked = grid([
        "..........",
        "......@@@.",
        "......@.@.",
        "S.....@@@.",
        "..........",
    ])
    for name in PLANNERS:
        res = run_planner(name, blocked, [(3, 0)], [(2, 7)], [400])
        assert not res.success[0] and res.timeout[0] and not res.collision[0], name  # a give-up is a timeout
        assert res.gave_up[0] or res.steps[0] == 400, name  # it gave up, or its budget ran out
    res = run_planner("dstar-lite", blocked, [(3, 0)], [(2, 7)], [400])
    assert res.gave_up[0] and res.steps[0] < 400
    assert run_planner("replan-astar", blocked, [(3, 0)], [(2, 7)], [400]).gave_up[0]
    assert run_planner("bug2", blocked, [(2, 5)], [(2, 7)], [400]).gave_up[0]


def _random_problems(rng, count, size=(14, 18), density=0.3):
    blocked = rng.random(size) < density
    free = np.argwhere(~blocked)
    pick = rng.choice(len(free), size=(count, 2))
    return blocked, free[pick[:, 0]], free[pick[:, 1]]


def knowledge_distance(illegal, goal):
    """f64[H, W]: shortest octile distance to ``goal`` over the moves not known illegal (plain Dijkstra)."""
    import heapq

    height, width = illegal.shape
    dist = np.full((height, width), np.inf)
    dist[goal] = 0.0
    todo = [(0.0, tuple(goal))]
    while todo:
        d, (r, c) = heapq.heappop(todo)
        if d > dist[r, c]:
            continue
        for k in range(8):
            if not (int(illegal[r, c]) >> k) & 1:
                nr, nc = r + int(DROW[k]), c + int(DCOL[k])
                nd = d + (np.sqrt(2) if k % 2 else 1.0)
                if nd < dist[nr, nc] - 1e-12:
                    dist[nr, nc] = nd
                    heapq.heappush(todo, (nd, (nr, nc)))
    return dist


@pytest.mark.parametrize("name,seed", [("dstar-lite", 7), ("dstar-lite", 8), ("dstar-lite", 9), ("replan-astar", 7)])
def test_every_move_is_optimal_on_the_knowledge(name, seed):
    """Replaying the walk: each move lies on a shortest path of the knowledge graph sensed so far."""
    rng = np.random.default_rng(seed)
    blocked, starts, goals = _random_problems(rng, 6, size=(12, 15))
    res = run_planner(name, blocked, starts, goals, [400] * 6, record_cells=True)
    ranges = range_maps(blocked)
    for i, (s, g) in enumerate(zip(starts, goals)):
        know = new_knowledge(*blocked.shape)
        cells = res.cells[i, : res.steps[i] + 1]
        for a, b in zip(cells[:-1], cells[1:]):
            sense(know, ranges[:, a[0], a[1]], int(a[0]), int(a[1]))
            dist = knowledge_distance(know.illegal, tuple(g))
            step = np.sqrt(2) if np.all(a != b) else 1.0
            assert np.isclose(dist[a[0], a[1]], step + dist[b[0], b[1]], rtol=0, atol=1e-9)
        assert res.success[i] == np.isfinite(astar(blocked, s, g).length)


@pytest.mark.parametrize("seed", range(4))
def test_dstar_lite_equals_replanning_astar(seed):
    rng = np.random.default_rng(seed)
    blocked, starts, goals = _random_problems(rng, 12)
    budgets = np.full(len(starts), 600)
    d = run_planner("dstar-lite-ties", blocked, starts, goals, budgets, record_cells=True)
    a = run_planner("replan-astar-ties", blocked, starts, goals, budgets, record_cells=True)
    np.testing.assert_array_equal(d.success, a.success)
    np.testing.assert_array_equal(d.gave_up, a.gave_up)
    np.testing.assert_allclose(d.length, a.length, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(d.cells, a.cells)  # the same deterministic tie-break: step for step
    for i, (s, g) in enumerate(zip(starts, goals)):
        reachable = np.isfinite(astar(blocked, s, g).length)
        assert d.success[i] == reachable and d.gave_up[i] == (not reachable)
        _check_path(blocked, d, i, s, g)


def test_lrta_h_admissible_and_trials_converge_to_optimal():
    rng = np.random.default_rng(5)
    blocked, starts, goals = _random_problems(rng, 6, size=(10, 12), density=0.25)
    steps = range_steps(blocked)
    checked = 0
    for s, g in zip(starts, goals):
        best = astar(blocked, s, g).length
        if not np.isfinite(best) or best == 0:
            continue
        h, lengths = lrta_table(steps, s, g, budget=2000, trials=60)
        truth = distance_field(blocked, g)
        learned = h >= 0
        assert np.all(h[learned] <= truth[learned] + 1e-4)
        assert np.isclose(lengths[-1], best, atol=1e-4) and np.isclose(lengths[-2], best, atol=1e-4)
        checked += 1
    assert checked >= 3
    res = run_planner("lrta", blocked, starts[:3], goals[:3], [2000] * 3, trials=5)
    assert res.trial_lengths.shape == (3, 5)
    np.testing.assert_array_equal(res.length[res.success], res.trial_lengths[res.success, 0])


@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_batch_equals_one_at_a_time(name):
    rng = np.random.default_rng(11)
    blocked, starts, goals = _random_problems(rng, 8)
    budgets = rng.integers(0, 80, size=len(starts))
    batch = run_planner(name, blocked, starts, goals, budgets, record_cells=True, workers=2)
    serial = run_planner(name, blocked, starts, goals, budgets, record_cells=True, mode="serial")
    for field in ("success", "timeout", "gave_up", "steps", "length", "cells", "trial_lengths"):
        np.testing.assert_array_equal(getattr(batch, field), getattr(serial, field))
    for i in range(len(starts)):
        one = run_planner(name, blocked, starts[i:i + 1], goals[i:i + 1], budgets[i:i + 1], record_cells=True)
        assert one.success[0] == batch.success[i] and one.steps[0] == batch.steps[i]
        np.testing.assert_array_equal(one.cells[0, : one.steps[0] + 1], batch.cells[i, : batch.steps[i] + 1])
    assert np.all(batch.success | batch.timeout | batch.gave_up)
    assert np.all(batch.success.astype(int) + batch.collision + batch.timeout == 1)  # a partition
    assert np.all(batch.success.astype(int) + (batch.timeout & ~batch.gave_up) + batch.gave_up == 1)
    ran_out = batch.timeout & ~batch.gave_up  # the budget ran out: every move used
    np.testing.assert_array_equal(batch.steps[ran_out], budgets[ran_out])


def test_prange_mode_equals_threads():
    rng = np.random.default_rng(2)
    blocked, starts, goals = _random_problems(rng, 6)
    a = run_planner("greedy", blocked, starts, goals, [50] * 6, record_cells=True, mode="prange")
    b = run_planner("greedy", blocked, starts, goals, [50] * 6, record_cells=True)
    np.testing.assert_array_equal(a.cells, b.cells)
    np.testing.assert_array_equal(a.length, b.length)


def test_run_problems_protocol_and_rollout_record():
    rng = np.random.default_rng(4)
    b1, s1, g1 = _random_problems(rng, 4, size=(9, 11))
    b2, s2, g2 = _random_problems(rng, 3, size=(13, 7))
    grids = [GridMap("one", b1), GridMap("two", b2)]
    steps = [len(astar(b, s, g).actions) if np.isfinite(astar(b, s, g).length) else -1
             for b, ss, gg in ((b1, s1, g1), (b2, s2, g2)) for s, g in zip(ss, gg)]
    map_index = np.array([0] * 4 + [1] * 3)
    starts, goals = np.concatenate([s1, s2]), np.concatenate([g1, g2])
    protocol = Protocol.strict(budget_factor=3.0)
    res = run_problems("dstar-lite", grids, map_index, starts, goals, steps, protocol, record_cells=True)
    for i in range(7):
        b = grids[map_index[i]].blocked
        budget = int(np.ceil(3.0 * steps[i])) if steps[i] >= 0 else 0
        one = run_planner("dstar-lite", b, starts[i:i + 1], goals[i:i + 1], [budget])
        assert one.steps[0] == res.steps[i] and one.success[0] == res.success[i]
    budgets = np.where(np.array(steps) >= 0, np.ceil(3.0 * np.array(steps)), 0).astype(int)
    assert res.cells.shape == (7, budgets.max() + 1, 2) and res.steps.dtype == np.int32
    assert res.length.dtype == np.float64 and res.agent == "dstar-lite"
    assert np.all(res.success.astype(int) + res.collision + res.timeout == 1)  # a give-up is a timeout
    ran_out = res.timeout & ~res.gave_up  # the budget ran out: every move used
    np.testing.assert_array_equal(res.steps[ran_out], budgets[ran_out])
    np.testing.assert_array_equal(res.effort, res.steps)  # an online agent's effort: its steps
    radius = run_problems("greedy", grids, map_index, starts, goals, steps, Protocol.paper())
    assert np.all(radius.steps <= 1000)


def test_user_mistakes_raise():
    with pytest.raises(JaxnavError, match="planner 'astar'"):
        run_planner("astar", U_TRAP, [U_START], [U_GOAL], [10])
    with pytest.raises(JaxnavError, match="outside"):
        run_planner("greedy", U_TRAP, [(40, 0)], [U_GOAL], [10])
    with pytest.raises(JaxnavError, match="blocked cell"):
        run_planner("lrta", U_TRAP, [U_START], [(2, 3)], [10])
    with pytest.raises(JaxnavError, match="trials"):
        run_planner("greedy", U_TRAP, [U_START], [U_GOAL], [10], trials=2)
    with pytest.raises(JaxnavError, match="problem 1: start"):
        run_problems("greedy", [GridMap("u", U_TRAP)], [0, 0], [U_START, (2, 4)], [U_GOAL, U_GOAL], [12, 12],
                     Protocol.strict())
    assert memory_per_agent("lrta", 512, 512) == 4 * 512 * 512
