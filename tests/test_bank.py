"""MapBank packing and gathers; ScenarioBatch construction."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.errors import JaxnavError
from jaxnav.maps.mapio import GridMap, Scenarios
from jaxnav.moves import NUM_MOVES, move_legal
from jaxnav.sim.bank import MapBank, build_bank, build_scenarios, cell_index, free_moves_at, is_free, pack, ranges_at
from jaxnav.sim.sensing import range_maps
from jaxnav.testing.paths import astar_python


def random_grid(rng, name, height, width, density=0.3):
    return GridMap(name, rng.random((height, width)) < density)


def scen_for(grid: GridMap, pairs) -> Scenarios:
    n = len(pairs)
    start = np.array([p[0] for p in pairs], np.int32).reshape(n, 2)
    goal = np.array([p[1] for p in pairs], np.int32).reshape(n, 2)
    return Scenarios(grid.name, grid.height, grid.width, np.zeros(n, np.int32), start, goal,
                     np.zeros(n), np.arange(2, n + 2, dtype=np.int32))


@pytest.fixture
def three_maps():
    rng = np.random.default_rng(7)
    return [random_grid(rng, "a", 5, 9), random_grid(rng, "b", 11, 3), random_grid(rng, "c", 1, 6)]


def test_packing_layout(three_maps):
    bank = build_bank(three_maps)
    assert isinstance(bank, MapBank) and bank.names == ("a", "b", "c")
    np.testing.assert_array_equal(bank.offset, [0, 45, 78])
    np.testing.assert_array_equal(bank.height, [5, 11, 1])
    np.testing.assert_array_equal(bank.width, [9, 3, 6])
    assert bank.total_cells == 45 + 33 + 6
    assert bank.blocked.shape == (85,) and bool(bank.blocked[-1])  # the sentinel
    assert bank.ranges.shape == (85, NUM_MOVES) and bank.ranges.dtype == jnp.float32
    for m, g in enumerate(three_maps):
        cells = slice(int(bank.offset[m]), int(bank.offset[m]) + g.height * g.width)
        np.testing.assert_array_equal(np.asarray(bank.blocked[cells]).reshape(g.blocked.shape), g.blocked)
        np.testing.assert_array_equal(np.asarray(bank.ranges[cells]).T.reshape(8, g.height, g.width),
                                      range_maps(g.blocked))


def test_bank_is_a_pytree_with_static_names(three_maps):
    bank = build_bank(three_maps)
    leaves, treedef = jax.tree_util.tree_flatten(bank)
    assert len(leaves) == 6
    assert jax.tree_util.tree_unflatten(treedef, leaves).names == bank.names


def test_gathers_match_numpy_everywhere(three_maps):
    bank = build_bank(three_maps)
    rows = [(m, r, c) for m, g in enumerate(three_maps)
            for r in range(-1, g.height + 1) for c in range(-1, g.width + 1)]
    rows = np.array(rows, np.int32)
    m, pos = jnp.asarray(rows[:, 0]), jnp.asarray(rows[:, 1:])
    free = np.asarray(jax.jit(jax.vmap(is_free, (None, 0, 0)))(bank, m, pos))
    moves = np.asarray(jax.jit(jax.vmap(free_moves_at, (None, 0, 0)))(bank, m, pos))
    ranges = np.asarray(jax.jit(jax.vmap(ranges_at, (None, 0, 0)))(bank, m, pos))
    index = np.asarray(jax.vmap(cell_index, (None, 0, 0))(bank, m, pos))
    for i, (mi, r, c) in enumerate(rows):
        g = three_maps[mi].blocked
        inside = 0 <= r < g.shape[0] and 0 <= c < g.shape[1]
        assert free[i] == (inside and not g[r, c])
        assert (index[i] == bank.total_cells) == (not inside)
        want = [inside and not g[r, c] and move_legal(g, r, c, k, cut_corners=True) for k in range(8)]
        np.testing.assert_array_equal(moves[i], want)
        if not inside:
            assert not ranges[i].any()


def test_memory_grows_with_maps_not_scenarios(three_maps):
    bank = build_bank(three_maps)
    g = three_maps[0]
    free = np.argwhere(~g.blocked)
    few = scen_for(g, [(free[0], free[1])] * 2)
    many = scen_for(g, [(free[0], free[1])] * 500)
    b_few = build_scenarios(bank, [(g, few)], astar_steps=[np.zeros(2, np.int32)])
    b_many = build_scenarios(bank, [(g, many)], astar_steps=[np.zeros(500, np.int32)])
    per_scenario = sum(np.asarray(a).nbytes for a in jax.tree_util.tree_leaves(b_many)) / 500
    assert per_scenario <= 32  # five small fields, never a map
    assert len(b_few) == 2 and len(b_many) == 500
    # the bank's size is the cells of the distinct maps: (8 ranges * 4 + 1 + 1) bytes per cell
    assert bank.nbytes() <= (bank.total_cells + 1) * 34 + 64


def test_build_scenarios_counts_astar_steps(three_maps):
    g = three_maps[0]
    free = [tuple(p) for p in np.argwhere(~g.blocked)]
    problems = [(free[0], free[-1]), (free[3], free[3]), (free[1], free[5])]
    b0 = tuple(np.argwhere(~three_maps[1].blocked)[0])
    bank, batch = pack([(three_maps[1], scen_for(three_maps[1], [(b0, b0)] * 2)),
                        (g, scen_for(g, problems))])
    assert bank.names == ("b", "a")
    np.testing.assert_array_equal(batch.map_index, [0, 0, 1, 1, 1])
    for i, (s, t) in enumerate(problems):
        length, _, cells = astar_python(g.blocked, s, t)
        want = len(cells) - 1 if np.isfinite(length) else -1
        assert batch.astar_steps[2 + i] == want
    np.testing.assert_array_equal(batch.start[2:], [p[0] for p in problems])
    sub = batch.take(np.array([4, 2]))
    np.testing.assert_array_equal(sub.goal, [problems[2][1], problems[0][1]])


def test_bank_errors(three_maps):
    with pytest.raises(JaxnavError, match="twice"):
        build_bank([three_maps[0], three_maps[0]])
    with pytest.raises(JaxnavError, match="at least one"):
        build_bank([])
    bank = build_bank(three_maps[:1])
    other = three_maps[1]
    with pytest.raises(JaxnavError, match="not in the bank"):
        build_scenarios(bank, [(other, scen_for(other, [((0, 0), (0, 0))]))], astar_steps=[np.zeros(1)])
    clash = GridMap("a", ~three_maps[0].blocked)
    with pytest.raises(JaxnavError, match="two different maps"):
        pack([(three_maps[0], scen_for(three_maps[0], [((0, 0), (0, 0))])),
              (clash, scen_for(clash, [((0, 0), (0, 0))]))], astar_steps=[np.zeros(1), np.zeros(1)])


def test_bank_from_real_dao_map(movingai):
    from jaxnav.maps.mapio import load_pair

    grid, scen = load_pair(movingai / "dao" / "lak110d.map.scen")  # 21x30, the smallest DAO map
    bank, batch = pack([(grid, scen.take(slice(0, 8)))])
    assert bank.total_cells == 21 * 30
    for i in range(8):
        length, _, cells = astar_python(grid.blocked, batch.start[i], batch.goal[i])
        assert abs(length - scen.optimal[i]) < 1e-4
        assert batch.astar_steps[i] == len(cells) - 1
