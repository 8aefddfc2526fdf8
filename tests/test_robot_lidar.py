"""The scanner's exact traversal against the slow fixed-step NumPy reference, on random maps."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.robot import lidar
from jaxnav.robot.world import Pose

STEP = 1e-3  # reference step, cells
_CAST = jax.jit(jax.vmap(lambda sm, a, b, c: lidar.cast(sm, 40.0, 40, a, b, c), in_axes=(None, 0, 0, 0)))
_FAST = jax.jit(jax.vmap(lambda sm, a, b, c: lidar.cast_fast(sm, 40.0, 40, a, b, c), in_axes=(None, 0, 0, 0)))


def _agree(blocked, fast, ref, ox, oy, ang):
    """Fast and reference agree within the reference's step, except where a beam clips a cell corner."""
    diff = ref - fast
    assert (diff > -1e-3).all(), "the traversal went past a blocked cell the reference found"
    bad = diff > STEP + 1e-3
    hx, hy = ox + fast * np.cos(ang), oy + fast * np.sin(ang)
    near_corner = (np.abs(hx - np.round(hx)) < 2 * STEP + 1e-3) & (np.abs(hy - np.round(hy)) < 2 * STEP + 1e-3)
    assert (~bad | near_corner).all(), np.flatnonzero(bad & ~near_corner)[:5]
    assert bad.mean() < 0.02


@pytest.mark.parametrize("seed,density", [(0, 0.15), (1, 0.35), (2, 0.05)])
@pytest.mark.parametrize("which", ["cast", "cast_fast"])
def test_cast_matches_reference_on_random_maps(seed, density, which):
    rng = np.random.default_rng(seed)
    blocked = rng.random((14, 17)) < density
    sm = lidar.prepare(blocked, 1.0)
    n = 300
    ox, oy, ang = rng.uniform(-1, 18, n), rng.uniform(-1, 15, n), rng.uniform(-math.pi, math.pi, n)  # some outside
    fn = _CAST if which == "cast" else _FAST
    fast = np.asarray(fn(sm, *(jnp.asarray(v, jnp.float32) for v in (ox, oy, ang))), np.float64)
    ref = lidar.cast_reference_np(blocked, ox, oy, ang, 40.0, STEP)
    _agree(blocked, fast, ref, ox, oy, ang)


def test_fast_cast_equals_the_two_lookup_cast_on_an_office_floor():
    from jaxnav.robot.world import office_floor

    world = office_floor(1, 8.0, 6.0, 0.05, rooms_per_side=2, furniture_per_room=2)
    sm = lidar.prepare(world.blocked, world.resolution)
    rng = np.random.default_rng(0)
    free = np.argwhere(~world.blocked)[rng.integers(int((~world.blocked).sum()), size=400)]
    ox, oy = free[:, 1] + rng.uniform(0, 1, 400), free[:, 0] + rng.uniform(0, 1, 400)
    ang = rng.uniform(-math.pi, math.pi, 400)
    args = [jnp.asarray(v, jnp.float32) for v in (ox, oy, ang)]
    one = jax.jit(jax.vmap(lambda a, b, c, f=lidar.cast: f(sm, 600.0, 500, a, b, c)))(*args)
    two = jax.jit(jax.vmap(lambda a, b, c, f=lidar.cast_fast: f(sm, 600.0, 500, a, b, c)))(*args)
    np.testing.assert_allclose(np.asarray(two), np.asarray(one), atol=1e-3)
    assert np.asarray(one).max() > 20  # some long beams


def test_axis_aligned_and_capped_beams():
    blocked = np.zeros((10, 10), bool)
    blocked[:, 7] = True
    sm = lidar.prepare(blocked, 1.0)
    angles = jnp.float32([0.0, math.pi, math.pi / 2, -math.pi / 2])
    got = np.asarray(_CAST(sm, jnp.full(4, 2.5), jnp.full(4, 4.5), angles))
    np.testing.assert_allclose(got, [4.5, 2.5, 5.5, 4.5], atol=1e-5)  # east to the wall at x = 7, then the edges
    capped = jax.jit(jax.vmap(lambda a: lidar.cast(sm, 3.0, 30, jnp.float32(2.5), jnp.float32(4.5), a)))(angles)
    np.testing.assert_allclose(np.asarray(capped), [3.0, 2.5, 3.0, 3.0], atol=1e-5)
    got = np.asarray(_FAST(sm, jnp.full(4, 2.5), jnp.full(4, 4.5), angles))
    np.testing.assert_allclose(got, [4.5, 2.5, 5.5, 4.5], atol=1e-5)
    capped = jax.jit(jax.vmap(lambda a: lidar.cast_fast(sm, 3.0, 30, jnp.float32(2.5), jnp.float32(4.5), a)))(angles)
    np.testing.assert_allclose(np.asarray(capped), [3.0, 2.5, 3.0, 3.0], atol=1e-5)


def test_scan_layout_noise_and_batches():
    blocked = np.zeros((40, 40), bool)
    blocked[:, 30] = True  # a wall 1.0 m ahead (0.05 m cells) of a robot at x = 0.5 facing +x
    s = lidar.ScanSettings(resolution=0.05)
    sm = lidar.prepare(blocked, 0.05)
    pose = Pose(jnp.float32([0.5, 0.5]), jnp.float32([1.0, 1.0]), jnp.float32([0.0, math.pi / 2]))
    r = np.asarray(lidar.make_scanner(sm, s)(pose))
    assert r.shape == (2, 720)
    angles = lidar.beam_angles(s)
    assert angles[0] == pytest.approx(-math.pi / 2) and angles[360] == pytest.approx(0.0, abs=1e-6)
    assert r[0, 360] == pytest.approx(1.0, abs=1e-4)  # straight ahead
    assert r[0, 0] == pytest.approx(1.0, abs=1e-4)  # right (-y) to the grid's edge at y = 0
    assert r[1, 0] == pytest.approx(1.0, abs=1e-4)  # facing +y its right is +x: the wall
    single = np.asarray(jax.jit(lambda p: lidar.scan(sm, s, p))(Pose(*(a[1] for a in pose))))
    np.testing.assert_allclose(single, r[1], atol=1e-5)
    noisy = lidar.ScanSettings(resolution=0.05, noise_std=0.01, dropout=0.2)
    rn = np.asarray(jax.jit(lambda p, k: lidar.scan(sm, noisy, p, k))(Pose(*(a[0] for a in pose)), jax.random.key(0)))
    assert 0.1 < (rn == noisy.max_range).mean() < 0.3
    kept = rn < noisy.max_range
    assert 0.003 < np.std(rn[kept] - r[0][kept]) < 0.03


@pytest.mark.parametrize("lanes", [7, 64])
def test_pool_equals_the_fast_cast_beam_by_beam(lanes):
    rng = np.random.default_rng(lanes)
    blocked = rng.random((20, 23)) < 0.12
    sm = lidar.prepare(blocked, 1.0)
    n = 250
    ox, oy, ang = (jnp.asarray(v, jnp.float32) for v in (rng.uniform(-1, 24, n), rng.uniform(-1, 21, n),
                                                          rng.uniform(-math.pi, math.pi, n)))
    pool = np.asarray(jax.jit(lambda a, b, c: lidar.cast_pool(sm, 30.0, 60, a, b, c, lanes))(ox, oy, ang))
    np.testing.assert_array_equal(pool, np.asarray(_FAST(sm, ox, oy, ang)))
    ref = lidar.cast_reference_np(blocked, np.asarray(ox), np.asarray(oy), np.asarray(ang), 30.0, STEP)
    _agree(blocked, pool.astype(np.float64), ref, *(np.asarray(v, np.float64) for v in (ox, oy, ang)))


def test_scan_pool_equals_scan_many():
    blocked = np.zeros((60, 80), bool)
    blocked[20:25, 30:50] = True
    blocked[40, :] = True
    s = lidar.ScanSettings(resolution=0.05)
    sm = lidar.prepare(blocked, 0.05)
    pose = Pose(jnp.float32([0.5, 1.2, 3.9]), jnp.float32([0.6, 1.8, 0.3]), jnp.float32([0.0, 2.0, -2.5]))
    many = np.asarray(lidar.make_scanner(sm, s)(pose))
    pooled = np.asarray(jax.jit(lambda p: lidar.scan_pool(sm, s, p, 300))(pose))
    np.testing.assert_allclose(pooled, many, atol=1e-5)


def test_with_beams_layouts_and_errors():
    from jaxnav.errors import InputError

    s = lidar.ScanSettings(resolution=0.05)
    assert lidar.with_beams(s, 720) == s  # the default layout exactly
    coarse = lidar.with_beams(s, 180)
    assert coarse.num_beams == 180 and coarse.angle_increment == pytest.approx(math.pi / 180)
    angles = lidar.beam_angles(coarse)
    assert angles[0] == pytest.approx(-math.pi / 2) and angles[-1] == pytest.approx(math.radians(89))
    for bad in (7, 0, 7201, 180.0, True, "180"):
        with pytest.raises(InputError, match=f"scanner beams = {bad!r}: expected an integer in 8..7200") as err:
            lidar.with_beams(s, bad)
        assert "\n" not in str(err.value)


@pytest.mark.parametrize("beams", [180, 360])
def test_coarser_scanner_reads_every_kth_beam_of_the_fine_one(beams):
    blocked = np.zeros((60, 80), bool)
    blocked[20:25, 30:50] = True
    blocked[40, 10:70] = True
    sm = lidar.prepare(blocked, 0.05)
    pose = Pose(jnp.float32([1.5, 2.2]), jnp.float32([1.6, 0.4]), jnp.float32([0.3, 2.0]))
    fine = np.asarray(lidar.make_scanner(sm, lidar.ScanSettings(resolution=0.05))(pose))
    coarse = np.asarray(lidar.make_scanner(sm, lidar.with_beams(lidar.ScanSettings(resolution=0.05), beams))(pose))
    assert coarse.shape == (2, beams)
    np.testing.assert_allclose(coarse, fine[:, :: 720 // beams], atol=2e-3)  # same angles up to float32 rounding
