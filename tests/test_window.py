"""The knowledge window and its distance field (issue 18): the window against knowledge.py's map cropped to it and
against its NumPy twin on random walks (with wrapping and forgetting), the converged field against a Dijkstra
twin, the field's move against the twin's, one compile for a batch, and the settings' errors."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.agents import field as F
from jaxnav.agents import window as W
from jaxnav.agents.ring import slot_offsets
from jaxnav.errors import ConfigError
from jaxnav.moves import DCOL, DROW
from jaxnav.planning import knowledge as kn
from jaxnav.sim.sensing import range_maps
from jaxnav.testing.rollout import _observe_np
from jaxnav.testing.window import NumpyWindow, _leaving_bits


def random_walk(blocked: np.ndarray, steps: int, seed: int, drift: list | None = None):
    """``(cells i32[T, 2], goal i32[2])``: a walk of legal moves from a random free cell (with ``drift``, a list of
    (drow, dcol) phases of equal length, moves towards the phase's direction are preferred, so the walk crosses the
    map and back); the goal is another random free cell."""
    rng = np.random.default_rng(seed)
    free = np.argwhere(~blocked)
    pos, goal = free[rng.integers(len(free))], free[rng.integers(len(free))]
    ranges = range_maps(blocked)
    cells = [pos]
    for t in range(steps - 1):
        legal = np.nonzero(ranges[:, pos[0], pos[1]] > 0)[0]
        if drift is not None:
            d = drift[t * len(drift) // steps]
            score = DROW[legal] * d[0] + DCOL[legal] * d[1] + rng.random(len(legal)) * 2.5
            k = legal[np.argmax(score)]
        else:
            k = rng.choice(legal)
        pos = pos + np.array([DROW[k], DCOL[k]])
        cells.append(pos)
    return np.asarray(cells, np.int32), goal.astype(np.int32)


def observations(blocked, cells, goal) -> np.ndarray:
    """f32[T, 11]: the raw observations along ``cells``."""
    ranges = range_maps(blocked)
    return np.stack([_observe_np(ranges[:, r, c], (r, c), goal, 0) for r, c in cells])


def run_window(cfg: W.WindowConfig, obs: np.ndarray):
    """The window state after each observation (stacked over T), by a jitted scan of :func:`field.step`, and its
    illegal bits u8[T, M, M] (ring layout)."""
    def body(state, o):
        state = F.step(cfg, state, o)
        return state, (state, W.window_illegal(state))

    return jax.jit(lambda o: jax.lax.scan(body, W.empty_window(cfg), o)[1])(jnp.asarray(obs))


def state_at(states, t):
    return jax.tree_util.tree_map(lambda x: x[t], states)


def device_views(run, t):
    """``(cells u8[M, M], illegal u8[M, M])`` of the window after step ``t`` of ``run_window``, map order."""
    s = state_at(run[0], t)
    return W.unrolled(s), W.unrolled(s, run[1][t])


def small_map(seed: int, size: int = 12, density: float = 0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.random((size, size)) < density


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_window_equals_knowledge_map_cropped(seed):
    """No forgetting (a 12x12 map inside a 32-cell window): the window is knowledge.py's map of the map padded with
    blocked cells, cropped to the window, at every step (cell states and illegal bits); the twin agrees."""
    cfg = W.WindowConfig(size=32)
    blocked = small_map(seed)
    cells, goal = random_walk(blocked, 40, seed)
    obs = observations(blocked, cells, goal)
    states = run_window(cfg, obs)
    m, h, pad = 32, 16, 32
    padded = np.pad(blocked, pad, constant_values=True)
    ranges = range_maps(padded)
    know = kn.new_knowledge(*padded.shape)
    twin = NumpyWindow(m)
    leaving = _leaving_bits(m)
    for t, (r, c) in enumerate(cells):
        kn.sense(know, ranges[:, r + pad, c + pad], r + pad, c + pad)
        rows, cols = slice(r + pad - h, r + pad + h), slice(c + pad - h, c + pad + h)
        cell, illegal = device_views(states, t)
        np.testing.assert_array_equal(cell, know.cell[rows, cols], err_msg=f"cells, step {t}")
        np.testing.assert_array_equal(illegal, know.illegal[rows, cols] | leaving, err_msg=f"illegal bits, step {t}")
        twin.update(obs[t])
        np.testing.assert_array_equal(twin.cells(), cell)
        np.testing.assert_array_equal(twin.illegal(), illegal)
    assert (cell == W.BLOCKED).sum() > 5 and (cell == W.FREE).sum() > 20  # the walk learned something


@pytest.mark.parametrize("size, side, steps", [(16, 40, 160), (64, 120, 400)])
def test_window_wraps_and_forgets_like_the_twin(size, side, steps):
    """A window on a larger map, a walk that crosses it several times: the ring wraps, cells leave and are
    forgotten, and the window equals its NumPy twin at every step (and holds less than the knowledge map). At 64
    cells a slot row is two words of bit rows (jaxnav.agents.bits), so column reads carry between words."""
    cfg = W.WindowConfig(size=size)
    blocked = small_map(5, size=side, density=0.12)
    cells, goal = random_walk(blocked, steps, 3, drift=[(1, 1), (-1, -1), (1, 0), (-1, 1)])
    span = cells.max(0) - cells.min(0)
    assert span.max() > size  # the walk moves farther than the window is wide
    obs = observations(blocked, cells, goal)
    states = run_window(cfg, obs)
    twin = NumpyWindow(size)
    forgot = 0
    for t in range(len(cells)):
        twin.update(obs[t])
        cell, illegal = device_views(states, t)
        np.testing.assert_array_equal(cell, twin.cells(), err_msg=f"cells, step {t}")
        np.testing.assert_array_equal(illegal, twin.illegal(), err_msg=f"illegal bits, step {t}")
        forgot += twin.forgotten
    assert forgot > 20  # cells really were forgotten


def test_edge_forms_and_ring_offsets_agree():
    """The edges' three forms agree on a walk's windows (edge_masks = edge_bits unpacked = ~window_illegal), relax
    with no sweeps leaves the field, and slot_offsets' power-of-two shortcut equals the plain modulo (and a size that
    is not a power of two takes the modulo)."""
    cfg = W.WindowConfig(size=16, sweeps=2)
    blocked = small_map(11, size=30, density=0.2)
    cells, goal = random_walk(blocked, 30, 5, drift=[(1, 1), (-1, 0)])
    states = run_window(cfg, observations(blocked, cells, goal))[0]
    for t in (3, 17, 29):
        s = state_at(states, t)
        bits = np.asarray(W.edge_bits(s))
        unpacked = ((bits[None] >> np.arange(8, dtype=np.uint8)[:, None, None]) & 1).astype(bool)
        np.testing.assert_array_equal(np.asarray(W.edge_masks(s)), unpacked)
        np.testing.assert_array_equal(np.asarray(W.window_illegal(s)), ~bits)
        np.testing.assert_array_equal(np.asarray(F.relax(cfg, s, 0).field), np.asarray(s.field))
    for size in (16, 64, 24):
        idx = np.arange(size)
        for centre in ([0, 0], [-37, 5], [1000, -999]):
            rows, cols = slot_offsets(size, jnp.asarray(centre, jnp.int32))
            np.testing.assert_array_equal(np.asarray(rows), np.mod(idx - centre[0] + size // 2, size) - size // 2)
            np.testing.assert_array_equal(np.asarray(cols), np.mod(idx - centre[1] + size // 2, size) - size // 2)


def converged(cfg, states, ts):
    """The fields of the states at steps ``ts``, swept to convergence from their carried fields (vmapped)."""
    picked = jax.tree_util.tree_map(lambda x: x[np.asarray(ts)], states)
    return jax.jit(jax.vmap(lambda s: F.converge(cfg, s)))(picked)


@pytest.mark.parametrize("border,size,blocked_seed,walk", [("all", 16, 5, 1), ("nearest", 16, 6, 2),
                                                           ("all", 32, 7, 3)])
def test_field_converges_to_the_dijkstra_transform(border, size, blocked_seed, walk):
    """After the window shifts and walls appear, sweeping the carried field (values must rise as well as fall)
    reaches the Dijkstra distance transform of the window's graph; the field's move equals the twin's."""
    cfg = W.WindowConfig(size=size, sweeps=2, border=border)
    blocked = small_map(blocked_seed, size=36, density=0.2)
    cells, goal = random_walk(blocked, 60, walk, drift=[(1, 0), (0, 1)])
    obs = observations(blocked, cells, goal)
    states = run_window(cfg, obs)[0]
    ts = list(range(0, 60, 6))
    done = converged(cfg, states, ts)
    twin = NumpyWindow(size)
    rose = 0
    for t in range(len(cells)):
        twin.update(obs[t])
        if t not in ts:
            continue
        s = state_at(done, ts.index(t))
        got = W.unrolled(s, s.field).astype(np.float64)
        want = twin.field(border)
        np.testing.assert_array_equal(np.isinf(got), np.isinf(want), err_msg=f"reachability, step {t}")
        fin = np.isfinite(want)
        np.testing.assert_allclose(got[fin], want[fin], rtol=1e-5, atol=1e-4, err_msg=f"field, step {t}")
        near, move = twin.move(border)
        np.testing.assert_allclose(np.asarray(F.neighbour_distances(s)), near, rtol=1e-5, atol=1e-4)
        assert int(F.field_move(s)) == move, f"step {t}"
        carried = W.unrolled(state_at(states, t), state_at(states, t).field)
        rose += int(np.sum(np.isfinite(carried) & (got > carried + 1e-3)))
    assert rose > 0  # some carried values had to rise


def test_field_rises_behind_a_new_wall():
    """A hand case: a free corridor's field, then a wall sensed across it: the cells behind it rise to the detour."""
    blocked = np.zeros((9, 9), bool)
    goal = np.array([4, 8], np.int32)
    cfg = W.WindowConfig(size=16, sweeps=1)
    far = _observe_np(range_maps(blocked)[:, 4, 0], (4, 0), goal, 0)
    s = F.converge(cfg, W.sense(cfg, W.empty_window(cfg), jnp.asarray(far)))
    before = float(F.neighbour_distances(s)[0])  # east, straight at the goal
    walled = blocked.copy()
    walled[1:, 4] = True  # a wall with a gap at the top row
    obs = _observe_np(range_maps(walled)[:, 4, 0], (4, 0), goal, 0)
    s = F.converge(cfg, W.sense(cfg, s, jnp.asarray(obs)))
    twin = NumpyWindow(16)
    twin.update(far)
    twin.update(obs)
    near, move = twin.move()
    assert np.isclose(before, 8.0)
    np.testing.assert_allclose(np.asarray(F.neighbour_distances(s)), near, rtol=1e-6)
    assert float(F.neighbour_distances(s)[0]) > before + 0.5  # around the sensed wall cell
    assert int(F.field_move(s)) == move


def test_policy_logits_pick_the_field_move():
    """The policy's plain argmax is field_move at every step of a walk (ties included)."""
    cfg = W.WindowConfig(size=16, sweeps=3)
    blocked = small_map(9, size=20, density=0.2)
    cells, goal = random_walk(blocked, 30, 4)
    states = run_window(cfg, observations(blocked, cells, goal))[0]
    logits = jax.vmap(F.field_logits)(states)
    moves = jax.vmap(F.field_move)(states)
    np.testing.assert_array_equal(np.argmax(np.asarray(logits), axis=1), np.asarray(moves))
    assert np.all(np.isfinite(np.asarray(logits)))


def test_batched_step_compiles_once():
    """jit(vmap(step)) over a batch of agents traces once for repeated calls with new observations."""
    cfg = W.WindowConfig(size=16, sweeps=2)
    traces = []

    def one(state, obs):
        traces.append(1)
        return F.step(cfg, state, obs)

    batched = jax.jit(jax.vmap(one))
    blocked = small_map(3, size=14, density=0.2)
    walks = [random_walk(blocked, 5, s) for s in range(6)]
    obs = np.stack([observations(blocked, c, g) for c, g in walks], axis=1)  # [T, B, 11]
    state = jax.vmap(lambda _: W.empty_window(cfg))(jnp.arange(6))
    for t in range(obs.shape[0]):
        state = batched(state, jnp.asarray(obs[t]))
    assert len(traces) == 1
    assert state.cell.shape == (6, 16, 16) and state.field.dtype == jnp.float32
    twin = NumpyWindow(16)
    for t in range(obs.shape[0]):
        twin.update(obs[t, 2])
    np.testing.assert_array_equal(W.unrolled(state_at(state, 2)), twin.cells())


@pytest.mark.parametrize("field,value,match", [("size", 48, "window.size"), ("size", 8, "window.size"),
                                               ("size", 1024, "window.size"), ("size", 64.0, "window.size"),
                                               ("sweeps", 0, "window.sweeps"), ("sweeps", 1.5, "window.sweeps"),
                                               ("border", "edge", "window.border")])
def test_bad_settings_are_one_line_errors(field, value, match):
    cfg = dataclasses.replace(W.WindowConfig(), **{field: value})
    with pytest.raises(ConfigError, match=match) as err:
        cfg.validate()
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match=match):
        F.field_policy(cfg)


def test_memory_per_agent():
    assert W.WindowConfig(size=64).bytes_per_agent() == 17_928  # 4 M^2 of field, 3 bit rows of 4 M (M / 32), 8
    state = W.empty_window(W.WindowConfig(size=32))
    assert sum(x.nbytes for x in jax.tree_util.tree_leaves(state)) == W.WindowConfig(size=32).bytes_per_agent()


def test_field_planner_rollout_equals_the_numpy_twin_cell_for_cell():
    """The device teacher (field_policy) through the batched rollout = NumpyFieldPlanner one step at a time through
    the NumPy reference rollout: the same cells, outcome and steps, on maps larger than the window (forgetting)."""
    from conftest import random_scenarios

    from jaxnav.maps.mapio import GridMap
    from jaxnav.sim.bank import build_bank
    from jaxnav.sim.rollout import rollout
    from jaxnav.sim.rules import Protocol
    from jaxnav.testing.rollout import rollout_reference
    from jaxnav.testing.window import NumpyFieldPlanner

    cfg = W.WindowConfig(size=16, sweeps=2)
    rng = np.random.default_rng(5)
    maps = [small_map(21, size=26, density=0.22), small_map(22, size=24, density=0.3)]
    batch = random_scenarios(maps, 4, rng, accept=lambda length, cells: length > 8)
    bank = build_bank([GridMap(f"w{m}", b) for m, b in enumerate(maps)])
    protocol = Protocol.strict()
    res = rollout(F.field_policy(cfg), {}, bank, batch, protocol, record_cells=True)
    init_np, apply_np = NumpyFieldPlanner.as_policy(cfg.size, cfg.sweeps, cfg.border)
    episodes = rollout_reference(init_np, apply_np, maps, batch, protocol)
    for i, ep in enumerate(episodes):
        assert (bool(res.success[i]), bool(res.timeout[i]), int(res.steps[i])) == (ep.success, ep.timeout, ep.steps), i
        np.testing.assert_array_equal(res.cells[i, : ep.steps + 1], np.array(ep.cells), err_msg=f"scenario {i}")
    assert 0 < sum(ep.success for ep in episodes) and max(ep.steps for ep in episodes) > cfg.size // 2
