"""The coarse level of the planner's memory (issue 24): its counts and field against the NumPy twin on random walks
whose ring wraps and forgets, its converged field against a Dijkstra twin on the same block graph, the fine field
with the coarse border condition against the window's Dijkstra twin once converged, the two-level field planner's
rollout against its NumPy twin cell for cell, and the settings' one-line errors."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_window import converged, observations, random_walk, small_map, state_at

from jaxnav.agents import coarse as C
from jaxnav.agents import field as F
from jaxnav.agents import window as W
from jaxnav.errors import ConfigError


def unrolled_coarse(state: C.CoarseState, x) -> np.ndarray:
    """``x`` [C, C] of a coarse ring in map order (index ``[i, j]`` = block offset ``(i - C/2, j - C/2)``)."""
    x = np.asarray(x)
    m = x.shape[0]
    centre = np.asarray(state.centre)
    rows = np.mod(centre[0] - m // 2 + np.arange(m), m)
    cols = np.mod(centre[1] - m // 2 + np.arange(m), m)
    return x[np.ix_(rows, cols)]


def run(cfg: W.WindowConfig, obs: np.ndarray):
    """The window states after each observation (stacked over T), by a jitted scan of :func:`field.step`."""
    def body(state, o):
        state = F.step(cfg, state, o)
        return state, state

    return jax.jit(lambda o: jax.lax.scan(body, W.empty_window(cfg), o)[1])(jnp.asarray(obs))


TWO_LEVEL = W.WindowConfig(size=16, sweeps=2, coarse=C.CoarseConfig(size=8, block=4, sweeps=1, wall_cost=3.0))


def twin_planner(cfg: W.WindowConfig):
    from jaxnav.testing.window import NumpyFieldPlanner

    return NumpyFieldPlanner(cfg.size, cfg.sweeps, cfg.border, cfg.unknown_cost, cfg.coarse)


def test_coarse_level_wraps_forgets_and_sweeps_like_the_twin():
    """A 16-cell window under an 8 x 8 ring of 4-cell blocks (32 cells) on a 64 x 64 map, a walk that crosses it
    several times: every step the known-blocked counts, the memories, and the swept coarse field equal the twin's bit for
    bit (the fine field to rounding); the ring really forgot blocks, and kept blocks the fine window had forgotten."""
    blocked = small_map(8, size=64, density=0.2)
    cells, goal = random_walk(blocked, 200, 4, drift=[(1, 1), (-1, -1), (1, 0), (0, -1)])
    assert (cells.max(0) - cells.min(0)).max() >= 40  # farther than the ring reaches
    obs = observations(blocked, cells, goal)
    states = run(TWO_LEVEL, obs)
    twin = twin_planner(TWO_LEVEL)
    forgot = remembered = 0
    for t in range(len(cells)):
        before = set(twin.coarse.memory)
        twin.step(obs[t])
        forgot += len(before - set(twin.coarse.memory))
        s = state_at(states, t)
        c = s.coarse
        np.testing.assert_array_equal(unrolled_coarse(c, c.blocked), twin.coarse.counts(), err_msg=f"counts, step {t}")
        np.testing.assert_array_equal(unrolled_coarse(c, c.memory), twin.coarse.memories(), err_msg=f"memory, step {t}")
        np.testing.assert_array_equal(unrolled_coarse(c, c.field), twin.coarse.dist, err_msg=f"coarse field, step {t}")
        # the fine field to float rounding (XLA may fuse the octile's multiply-add; the moves are checked exactly by
        # the rollout test below)
        np.testing.assert_allclose(W.unrolled(s, s.field), twin.dist, rtol=1e-6, err_msg=f"fine field, step {t}")
        inside = {twin.coarse.block_of(q) for q in twin.window.cell}
        remembered += sum(1 for blk in twin.coarse.memory if blk not in inside)
    assert forgot > 5 and remembered > 50  # blocks left the ring; the ring kept what the window had dropped


def test_coarse_field_converges_to_the_dijkstra_transform():
    """Swept to convergence from its carried values, the coarse field is the fixed point of the floored operator by
    Dijkstra on the same block graph; the memories' floors bind somewhere (a block's value is its memory)."""
    cfg = dataclasses.replace(TWO_LEVEL, coarse=C.CoarseConfig(size=16, block=4, sweeps=1, wall_cost=2.0))
    blocked = small_map(9, size=48, density=0.1)
    blocked[8:20, 4:40] = True  # a long wall: a detour the fine window sees and the memory keeps
    cells, goal = random_walk(blocked, 120, 6, drift=[(1, 0), (0, 1), (-1, 0)])
    obs = observations(blocked, cells, goal)
    states = run(cfg, obs)
    twin = twin_planner(cfg)
    binding = 0
    for t in range(len(cells)):
        twin.step(obs[t])
        if t % 20 != 19:
            continue
        s = state_at(states, t).coarse
        done = jax.jit(lambda st: C.converge(cfg.coarse, st))(s)
        got = unrolled_coarse(done, done.field).astype(np.float64)
        want = twin.coarse.dijkstra()
        np.testing.assert_array_equal(np.isinf(got), np.isinf(want), err_msg=f"reachability, step {t}")
        fin = np.isfinite(want)
        np.testing.assert_allclose(got[fin], want[fin], rtol=1e-5, err_msg=f"field, step {t}")
        mem = twin.coarse.memories()
        binding += int(np.sum(np.isfinite(mem) & (np.abs(want - mem) < 1e-4) & (mem > 0)))
    assert binding > 0


def test_fine_field_with_the_coarse_border_converges_to_the_dijkstra_transform():
    """The fine field, its border cells started at max(octile, the coarse distance of their block), converges to the
    window's Dijkstra transform with the same sources (the twin window's, given the twin coarse level); the field's
    move equals the twin's, and the coarse border changes the field (it is not the free-space one)."""
    blocked = small_map(12, size=56, density=0.18)
    cells, goal = random_walk(blocked, 90, 7, drift=[(1, 1), (0, -1)])
    obs = observations(blocked, cells, goal)
    states = run(TWO_LEVEL, obs)
    ts = list(range(9, 90, 10))
    done = converged(TWO_LEVEL, states, ts)
    plain = converged(dataclasses.replace(TWO_LEVEL, coarse=C.CoarseConfig()), states._replace(coarse=None), ts)
    twin = twin_planner(TWO_LEVEL)
    differ = 0
    for t in range(len(cells)):
        twin.step(obs[t])
        if t not in ts:
            continue
        s = state_at(done, ts.index(t))
        got = W.unrolled(s, s.field).astype(np.float64)
        want = twin.window.field("all", coarse=twin.coarse)
        np.testing.assert_array_equal(np.isinf(got), np.isinf(want), err_msg=f"reachability, step {t}")
        fin = np.isfinite(want)
        np.testing.assert_allclose(got[fin], want[fin], rtol=1e-5, atol=1e-4, err_msg=f"field, step {t}")
        near, move = twin.window.move("all", coarse=twin.coarse)
        np.testing.assert_allclose(np.asarray(F.neighbour_distances(s)), near, rtol=1e-5, atol=1e-4)
        assert int(F.field_move(s)) == move, f"step {t}"
        p = state_at(plain, ts.index(t))
        a, b = np.asarray(p.field), np.asarray(s.field)
        both = np.isfinite(a) & np.isfinite(b)
        differ += int(np.sum(np.abs(a[both] - b[both]) > 1e-3))
    assert differ > 0


def test_two_level_field_planner_rollout_equals_the_numpy_twin_cell_for_cell():
    """The two-level free-space planner through the batched rollout = NumpyFieldPlanner with a NumpyCoarse one step at
    a time through the NumPy reference rollout: the same cells, outcomes and steps, on maps larger than the ring."""
    from conftest import random_scenarios

    from jaxnav.maps.mapio import GridMap
    from jaxnav.sim.bank import build_bank
    from jaxnav.sim.rollout import rollout
    from jaxnav.sim.rules import Protocol
    from jaxnav.testing.rollout import rollout_reference
    from jaxnav.testing.window import NumpyFieldPlanner

    cfg = TWO_LEVEL
    rng = np.random.default_rng(3)
    maps = [small_map(31, size=44, density=0.22), small_map(32, size=40, density=0.28)]
    batch = random_scenarios(maps, 3, rng, accept=lambda length, cells: length > 14)
    bank = build_bank([GridMap(f"c{m}", b) for m, b in enumerate(maps)])
    protocol = Protocol.strict()
    res = rollout(F.field_policy(cfg), {}, bank, batch, protocol, record_cells=True)
    init_np, apply_np = NumpyFieldPlanner.as_policy(cfg.size, cfg.sweeps, cfg.border, (), cfg.coarse)
    episodes = rollout_reference(init_np, apply_np, maps, batch, protocol)
    for i, ep in enumerate(episodes):
        assert (bool(res.success[i]), bool(res.timeout[i]), int(res.steps[i])) == (ep.success, ep.timeout, ep.steps), i
        np.testing.assert_array_equal(res.cells[i, : ep.steps + 1], np.array(ep.cells), err_msg=f"scenario {i}")
    assert 0 < sum(ep.success for ep in episodes) and max(ep.steps for ep in episodes) > 16


def test_memory_per_agent_and_name():
    cfg = W.WindowConfig(size=32, sweeps=4, coarse=C.CoarseConfig(size=32, block=8))
    state = W.empty_window(cfg)
    assert sum(x.nbytes for x in jax.tree_util.tree_leaves(state)) == cfg.bytes_per_agent() == 4_488 + 9_224
    assert F.field_name(cfg) == "window-field-m32-k4-c32x8k2w1"
    from jaxnav.agents.registry import window_field_agent

    policy = window_field_agent(F.field_name(cfg)).policy  # the evaluation's name for it builds the same planner
    assert policy.name == F.field_name(cfg)
    with pytest.raises(ConfigError, match="window.coarse.block"):
        window_field_agent("window-field-m32-k4-c32x3k2w1")
    assert W.empty_window(W.WindowConfig()).coarse is None  # no coarse level: the window's carry as before


@pytest.mark.parametrize("coarse,match", [
    (C.CoarseConfig(size=12), "window.coarse.size"),
    (C.CoarseConfig(size=32, block=3), "window.coarse.block"),
    (C.CoarseConfig(size=32, sweeps=0), "window.coarse.sweeps"),
    (C.CoarseConfig(size=32, wall_cost=float("nan")), "window.coarse.wall_cost"),
    (C.CoarseConfig(size=32, block=16), "window.coarse.block"),
    (C.CoarseConfig(size=8, block=4), "window.coarse.size = 8 must be at least"),
])
def test_bad_coarse_settings_are_one_line_errors(coarse, match):
    with pytest.raises(ConfigError, match=match) as err:
        W.WindowConfig(size=32, coarse=coarse).validate()
    assert "\n" not in str(err.value)


def test_coarse_level_needs_the_all_border():
    with pytest.raises(ConfigError, match="window.border must be all"):
        W.WindowConfig(size=32, border="nearest", coarse=C.CoarseConfig(size=16)).validate()


def test_bad_coarse_key_in_a_preset_names_it(tmp_path):
    from jaxnav.training import config as config_lib

    path = tmp_path / "bad.yaml"
    path.write_text("base: tiny\nmodels:\n  - kind: planner-lstm\n    name: p\n    window:\n      size: 32\n"
                    "      coarse:\n        size: 32\n        blok: 8\n")
    with pytest.raises(ConfigError, match="blok") as err:
        config_lib.load_yaml(path)
    assert "\n" not in str(err.value)
