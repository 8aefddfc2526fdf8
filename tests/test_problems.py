"""The one host problem batch (jaxnav.sim.problems.Problems) and its conversion (Problems.batch_on)."""

from __future__ import annotations

import numpy as np
import pytest

from jaxnav.errors import JaxnavError
from jaxnav.maps.mapio import GridMap, Scenarios
from jaxnav.sim.bank import build_bank
from jaxnav.sim.problems import Problems


def four_problems(**overrides) -> Problems:
    """Four problems on maps "a" (index 0) and "b" (index 1), written out by hand."""
    fields = dict(family="f", map_paths=("a.map.scen", "b.map.scen"), map_names=("a", "b"),
                  map_index=np.array([1, 0, 1, 0], np.int32),
                  start=np.array([[0, 0], [1, 1], [2, 0], [0, 2]], np.int32),
                  goal=np.array([[2, 2], [0, 0], [0, 1], [2, 2]], np.int32),
                  optimal=np.array([2 * np.sqrt(2), np.sqrt(2), 1 + np.sqrt(2), 2.0]),
                  line=np.array([7, 3, 9, 5], np.int32))
    return Problems(**{**fields, **overrides})


def test_take_keeps_the_maps_and_every_row_field():
    problems = four_problems(astar_steps=np.array([2, 1, 2, 2], np.int32))
    sub = problems.take(np.array([2, 0]))
    assert len(sub) == 2 and sub.map_names == ("a", "b") and sub.family == "f"
    np.testing.assert_array_equal(sub.start, [[2, 0], [0, 0]])
    np.testing.assert_array_equal(sub.line, [9, 7])
    np.testing.assert_array_equal(sub.astar_steps, [2, 2])
    assert sub.keys() == [("b", 9), ("b", 7)]
    assert problems.take(np.array([False, True, False, False])).keys() == [("a", 3)]
    assert four_problems().take(np.array([1])).astar_steps is None


def test_with_astar_steps_checks_the_length():
    problems = four_problems().with_astar_steps([2, 1, 2, 2])
    assert problems.astar_steps.dtype == np.int32 and problems.astar_steps.tolist() == [2, 1, 2, 2]
    with pytest.raises(JaxnavError, match=r"astar_steps has shape \(3,\), expected \(4,\)"):
        four_problems().with_astar_steps([1, 2, 3])


def test_problem_batch_maps_names_to_bank_indices():
    grids = [GridMap("b", np.zeros((3, 3), bool)), GridMap("z", np.ones((2, 2), bool)), GridMap("a", np.zeros((3, 3), bool))]
    bank = build_bank(grids)  # "a" is bank map 2, "b" bank map 0
    batch = four_problems(astar_steps=np.array([2, 1, 2, 2], np.int32)).batch_on(bank)
    np.testing.assert_array_equal(batch.map_index, [0, 2, 0, 2])
    np.testing.assert_array_equal(batch.start, four_problems().start)
    np.testing.assert_array_equal(batch.goal, four_problems().goal)
    np.testing.assert_array_equal(batch.optimal, four_problems().optimal.astype(np.float32))
    np.testing.assert_array_equal(batch.astar_steps, [2, 1, 2, 2])
    assert batch.optimal.dtype == np.float32 and batch.map_index.dtype == np.int32
    with pytest.raises(JaxnavError, match="no A\\* step counts"):
        four_problems().batch_on(bank)
    with pytest.raises(JaxnavError, match="'a' is not in the bank"):
        four_problems(astar_steps=np.zeros(4, np.int32)).batch_on(build_bank(grids[:2]))


def test_dagger_draws_problems_of_the_one_class():
    from jaxnav.training import dagger

    grid = GridMap("open", np.zeros((4, 5), bool))
    start = np.array([[0, 0], [3, 4], [1, 1]], np.int32)
    goal = np.array([[0, 3], [3, 0], [1, 1]], np.int32)  # the last one has optimal 0: never drawn
    scen = Scenarios("open", 4, 5, np.zeros(3, np.int32), start, goal, np.array([3.0, 4.0, 0.0]),
                     np.array([2, 3, 4], np.int32), path="x/open.map.scen")
    problems = dagger.draw_problems([(grid, scen)], 6, 10.0, np.random.default_rng(0))
    assert isinstance(problems, Problems) and len(problems) == 6
    assert problems.family == "train" and problems.map_names == ("open",) and problems.map_paths == ("x/open.map.scen",)
    row = np.where(problems.line == 2, 0, 1)  # each drawn problem's row of the scenario file, from its line
    assert set(problems.line.tolist()) == {2, 3}
    np.testing.assert_array_equal(problems.start, start[row])
    np.testing.assert_array_equal(problems.goal, goal[row])
    np.testing.assert_array_equal(problems.optimal, np.where(row == 0, 3.0, 4.0))
    np.testing.assert_array_equal(problems.astar_steps, np.where(row == 0, 3, 4))
    assert problems.map_index.dtype == np.int32 and problems.optimal.dtype == np.float64
