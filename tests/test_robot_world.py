"""Kinematics, the round-robot collision check and the map makers of jaxnav.robot.world."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.errors import JaxnavError
from jaxnav.robot import world as W


def test_drive_turns_then_moves():
    p = W.drive(W.Pose(jnp.float32(1.0), jnp.float32(2.0), jnp.float32(0.0)), math.pi / 2, 0.25)
    np.testing.assert_allclose([p.x, p.y, p.heading], [1.0, 2.25, math.pi / 2], atol=1e-6)
    p = W.drive(W.Pose(jnp.float32(0.0), jnp.float32(0.0), jnp.float32(3.0)), 1.0, 0.0)
    assert -math.pi <= float(p.heading) < math.pi  # wrapped
    np.testing.assert_allclose(float(p.heading), 4.0 - 2 * math.pi, atol=1e-6)


def test_disc_hits_hand_cases():
    blocked = np.zeros((10, 10), bool)
    blocked[5, 5] = True  # cell box x in [0.5, 0.6), y in [0.5, 0.6) at 0.1 m a cell
    def hit(x, y, r=0.1):
        return bool(W.disc_hits(blocked, 0.1, r, jnp.float32(x), jnp.float32(y)))

    assert hit(0.55, 0.55)  # centre inside the cell
    assert hit(0.45, 0.55, 0.06)  # 0.05 m from the box's left side
    assert not hit(0.45, 0.55, 0.04)
    assert not hit(0.42, 0.42, 0.1)  # corner distance sqrt(2) * 0.08 = 0.113 > 0.1
    assert hit(0.43, 0.43, 0.1)  # sqrt(2) * 0.07 = 0.099 < 0.1
    assert hit(0.05, 0.5, 0.1)  # leaves the grid on the left
    assert not hit(0.15, 0.2, 0.1)


def test_segment_hits_sees_a_thin_wall():
    blocked = np.zeros((20, 20), bool)
    blocked[:, 10] = True  # a wall one cell thick at x in [1.0, 1.1)
    start = W.Pose(jnp.float32(0.5), jnp.float32(1.0), jnp.float32(0.0))
    assert bool(jax.jit(lambda p: W.segment_hits(blocked, 0.1, 0.1, p, 1.0))(start))  # drives through it
    assert not bool(jax.jit(lambda p: W.segment_hits(blocked, 0.1, 0.1, p, 0.35))(start))  # stops 0.05 m short


def test_inflate_matches_a_numpy_reference():
    rng = np.random.default_rng(0)
    blocked = rng.random((8, 9)) < 0.2
    res, r = 0.1, 0.12
    inflated = W.inflate(blocked, res, r)
    rows, cols = np.nonzero(blocked)
    for i in range(8):
        for j in range(9):
            cx, cy = j + 0.5, i + 0.5  # in cells
            gx = np.maximum(np.maximum(cols - cx, cx - (cols + 1)), 0)
            gy = np.maximum(np.maximum(rows - cy, cy - (rows + 1)), 0)
            near = (np.hypot(gx, gy) * res < r).any()
            off = min(cx, cy, 9 - cx, 8 - cy) * res < r
            assert inflated[i, j] == (near or off), (i, j)


def test_office_floor_is_seeded_and_walled():
    a, b = W.office_floor(3, 8.0, 6.0, 0.1, rooms_per_side=2), W.office_floor(3, 8.0, 6.0, 0.1, rooms_per_side=2)
    assert np.array_equal(a.blocked, b.blocked) and a.blocked.shape == (60, 80)
    assert a.blocked[0].all() and a.blocked[:, 0].all() and a.blocked[-1].all() and a.blocked[:, -1].all()
    assert not np.array_equal(a.blocked, W.office_floor(4, 8.0, 6.0, 0.1, rooms_per_side=2).blocked)
    lab = W.office_floor(0, 6.0, 4.0, 0.1, rooms_per_side=0, furniture_per_room=3)
    assert 0.0 < lab.blocked[2:-2, 2:-2].mean() < 0.3


def test_clearance_is_a_lower_bound():
    rng = np.random.default_rng(1)
    blocked = rng.random((12, 12)) < 0.15
    clear = W.clearance_np(blocked, 1.0)
    rows, cols = np.nonzero(blocked)
    for r in range(12):
        for c in range(12):
            gx = np.maximum(np.abs(cols - c) - 0.5, 0)
            gy = np.maximum(np.abs(rows - r) - 0.5, 0)
            exact = min(np.hypot(gx, gy).min(initial=np.inf), r + 0.5, c + 0.5, 11.5 - r, 11.5 - c)
            assert clear[r, c] <= exact + 1e-6


def test_load_movingai(tmp_path):
    p = tmp_path / "t.map"
    p.write_text("type octile\nheight 2\nwidth 3\nmap\n..@\n...\n")
    w = W.load_movingai(p, 0.25)
    assert w.blocked.tolist() == [[False, False, True], [False, False, False]] and w.size_m == (0.75, 0.5)
    with pytest.raises(JaxnavError, match="cell size"):
        W.load_movingai(p, 0.0)
