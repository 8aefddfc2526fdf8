"""The eight ranges and the observation: fast paths against the ray walk and hand-computed cases."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from jaxnav.maps.mapio import GridMap
from jaxnav.moves import SQRT2
from jaxnav.sim.bank import build_bank, ranges_at
from jaxnav.sim.sensing import initial_prev_action, legal_moves_map, observe, range_maps
from jaxnav.testing.paths import ray_walk_ranges

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def ray_walk_all(blocked: np.ndarray) -> np.ndarray:
    """f64[8, H, W] from the slow reference, free cells only (blocked cells stay 0)."""
    out = np.zeros((8,) + blocked.shape)
    for r in range(blocked.shape[0]):
        for c in range(blocked.shape[1]):
            if not blocked[r, c]:
                out[:, r, c] = ray_walk_ranges(blocked, r, c)
    return out


@st.composite
def grids(draw, max_side: int = 9):
    """Small random maps: any shape from 1x1 (1xN and Nx1 included), any density, all-free and all-blocked."""
    height = draw(st.integers(1, max_side))
    width = draw(st.integers(1, max_side))
    kind = draw(st.sampled_from(["random", "random", "random", "free", "blocked"]))
    if kind == "free":
        return np.zeros((height, width), bool)
    if kind == "blocked":
        return np.ones((height, width), bool)
    return draw(arrays(bool, (height, width)))


@SETTINGS
@given(grids())
def test_range_maps_equal_ray_walk(blocked):
    got = range_maps(blocked)
    assert got.dtype == np.float32 and got.shape == (8,) + blocked.shape
    np.testing.assert_allclose(got, ray_walk_all(blocked), rtol=0, atol=1e-5)


@pytest.mark.parametrize("shape", [(1, 7), (7, 1), (1, 1)])
def test_range_maps_thin_maps(shape):
    blocked = np.zeros(shape, bool)
    ranges = range_maps(blocked)
    if shape[0] == 1:  # a row: only E and W, counting the cells to each end
        np.testing.assert_array_equal(ranges[0, 0], np.arange(shape[1])[::-1])
        np.testing.assert_array_equal(ranges[4, 0], np.arange(shape[1]))
    if shape[1] == 1:
        np.testing.assert_array_equal(ranges[2, :, 0], np.arange(shape[0])[::-1])
    assert not ranges[[1, 3, 5, 7]].any()  # no diagonal fits in one row or column


def test_range_maps_corner_rule_and_legality():
    blocked = np.array([[0, 1, 0],
                        [0, 0, 0],
                        [0, 0, 0]], bool)
    ranges = range_maps(blocked)
    # From (1, 0): NE would cut the blocked corner (0, 1): range 0; E runs 2 cells.
    assert ranges[7, 1, 0] == 0 and ranges[0, 1, 0] == 2
    # From (2, 0): NE to (1, 1) is fine, the next NE to (0, 2) cuts (0, 1): one step.
    assert ranges[7, 2, 0] == pytest.approx(SQRT2)
    np.testing.assert_array_equal(ranges > 0, legal_moves_map(blocked))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(grids(max_side=7), min_size=1, max_size=4), st.data())
def test_bank_gather_equals_ray_walk(maps, data):
    grids_ = [GridMap(f"m{i}", b) for i, b in enumerate(maps)]
    bank = build_bank(grids_)
    gather = jax.jit(jax.vmap(ranges_at, in_axes=(None, 0, 0)))
    rows, want = [], []
    for m, b in enumerate(maps):
        for _ in range(6):
            r = data.draw(st.integers(-1, b.shape[0]))
            c = data.draw(st.integers(-1, b.shape[1]))
            rows.append((m, r, c))
            inside = 0 <= r < b.shape[0] and 0 <= c < b.shape[1]
            want.append(ray_walk_ranges(b, r, c) if inside and not b[r, c] else np.zeros(8))
    rows = np.array(rows, np.int32)
    got = gather(bank, jnp.asarray(rows[:, 0]), jnp.asarray(rows[:, 1:]))
    np.testing.assert_allclose(np.asarray(got), np.array(want), rtol=0, atol=1e-5)


def test_observe_hand_computed():
    ranges = np.arange(8, dtype=np.float32) * 3
    obs = np.asarray(observe(ranges, jnp.array([2, 3]), jnp.array([5, 7]), jnp.int32(6)))
    assert obs.shape == (11,) and obs.dtype == np.float32
    np.testing.assert_array_equal(obs[:8], ranges)
    # goal 3 rows down and 4 columns right: angle atan2(3, 4) (positive = towards S), distance 5
    assert obs[8] == pytest.approx(math.atan2(3, 4))
    assert obs[9] == pytest.approx(5.0)
    assert obs[10] == 6.0


@pytest.mark.parametrize("delta, angle", [((0, 1), 0.0), ((1, 0), math.pi / 2), ((0, -1), math.pi),
                                          ((-1, 0), -math.pi / 2), ((1, 1), math.pi / 4), ((-2, 2), -math.pi / 4)])
def test_observe_angle_frame_matches_move_angles(delta, angle):
    obs = observe(np.zeros(8, np.float32), jnp.array([4, 4]), jnp.array([4 + delta[0], 4 + delta[1]]), 0)
    assert float(obs[8]) == pytest.approx(angle)
    assert float(obs[9]) == pytest.approx(math.hypot(*delta))


def test_observe_cap():
    ranges = np.array([0, 1, 2, 10, 50, 3, 7.5, 100], np.float32)
    obs = np.asarray(observe(ranges, jnp.array([0, 0]), jnp.array([0, 0]), 2, range_cap=5.0))
    np.testing.assert_array_equal(obs[:8], [0, 1, 2, 5, 5, 3, 5, 5])
    assert obs[8] == 0 and obs[9] == 0 and obs[10] == 2


@settings(max_examples=200, deadline=None)
@given(st.integers(-40, 40), st.integers(-40, 40))
def test_initial_prev_action_is_nearest_move(drow, dcol):
    want = 0 if drow == dcol == 0 else round(math.degrees(math.atan2(drow, dcol)) / 45) % 8
    assert int(initial_prev_action((3, 4), (3 + drow, 4 + dcol))) == want
    assert int(initial_prev_action(jnp.array([3, 4]), jnp.array([3 + drow, 4 + dcol]), xp=jnp)) == want


@pytest.mark.parametrize("cut_corners", [False, True])
def test_legal_moves_map_is_the_scalar_rule(cut_corners):
    """moves.legal_moves_map (vectorised) equals moves.move_legal at every cell, move and corner rule."""
    from jaxnav.moves import legal_moves_map as vectorised
    from jaxnav.moves import move_legal

    rng = np.random.default_rng(7)
    for shape in [(1, 1), (3, 5), (9, 7)]:
        blocked = rng.random(shape) < 0.35
        want = np.array([[[move_legal(blocked, r, c, k, cut_corners) for c in range(shape[1])]
                          for r in range(shape[0])] for k in range(8)])
        np.testing.assert_array_equal(vectorised(blocked, cut_corners), want)
