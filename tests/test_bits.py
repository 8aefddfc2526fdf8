"""jaxnav.agents.bits: the window's bit rows against NumPy's boolean arrays (both word layouts: one word a row at
M <= 32, several above; M = 16 keeps its unused high bits zero)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.agents import bits

SIZES = (16, 32, 64, 128)


def random_mask(size: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((size, size)) < 0.4


@pytest.mark.parametrize("size", SIZES)
def test_pack_unpack_and_layout(size):
    mask = random_mask(size, size)
    packed = bits.pack(mask)
    width, words = bits.layout(size)
    assert packed.shape == (size, words) and packed.dtype == np.uint32 and width * words == size
    np.testing.assert_array_equal(np.asarray(bits.unpack(jnp.asarray(packed))), mask)
    # slot (r, c) is bit c mod w of word c // w
    r, c = 3, size - 1
    assert bool(packed[r, c // width] >> (c % width) & 1) == mask[r, c]
    if width < bits.WORD:
        assert not np.any(packed >> width)  # no bit past the row's slots
    batched = np.stack([mask, ~mask])
    np.testing.assert_array_equal(np.asarray(bits.unpack(jnp.asarray(bits.pack(batched)))), batched)


@pytest.mark.parametrize("size", SIZES)
def test_read_is_the_toroidal_read_at_every_offset(size):
    mask = random_mask(size, 1 + size)
    packed = jnp.asarray(bits.pack(mask))
    offsets = [(a, b) for a in range(-2, 3) for b in range(-2, 3)] + [(0, 17), (-5, -31)]

    @jax.jit
    def reads(x):
        return jnp.stack([bits.read(x, a, b) for a, b in offsets])

    got = np.asarray(reads(packed))
    for (a, b), word in zip(offsets, got):
        want = np.roll(mask, (-a, -b), axis=(0, 1))  # want[s] = mask[s + (a, b)]
        np.testing.assert_array_equal(np.asarray(bits.unpack(jnp.asarray(word))), want, err_msg=f"offset {(a, b)}")
        if size < bits.WORD:
            assert not np.any(word >> size), (a, b)


@pytest.mark.parametrize("size", SIZES)
def test_invert_select_one_bit_and_bits_at(size):
    rng = np.random.default_rng(size)
    mask = random_mask(size, 2 + size)
    x = jnp.asarray(bits.pack(mask))
    np.testing.assert_array_equal(np.asarray(bits.unpack(bits.invert(x))), ~mask)
    rows, cols = rng.random(size) < 0.5, rng.random(size) < 0.5
    got = bits.unpack(bits.select_rows(jnp.asarray(rows), bits.pack_columns(jnp.asarray(cols))))
    np.testing.assert_array_equal(np.asarray(got), rows[:, None] & cols[None, :])
    col, valid = rng.integers(size, size=size), rng.random(size) < 0.7
    want = np.zeros((size, size), bool)
    want[np.arange(size)[valid], col[valid]] = True
    got = bits.unpack(bits.one_bit(size, jnp.asarray(col, jnp.int32), jnp.asarray(valid)))
    np.testing.assert_array_equal(np.asarray(got), want)
    r, c = rng.integers(size, size=5).astype(np.int32), rng.integers(size, size=4).astype(np.int32)
    np.testing.assert_array_equal(np.asarray(bits.bits_at(x, jnp.asarray(r), jnp.asarray(c)))[0], mask[np.ix_(r, c)])
    spread = np.asarray(bits.spread(x))
    np.testing.assert_array_equal((spread & np.asarray(bits.column_bits(size))) != 0, mask)


@pytest.mark.parametrize("size", SIZES)
def test_planes_are_read_each_on_its_own_ring(size):
    """Three planes one above the other: a reader with ``size`` wraps each plane's rows within the plane, plane() and
    bits_at() pick them out; without ``size`` the rows would wrap across the planes (the test fails then)."""
    masks = [random_mask(size, 10 + i + size) for i in range(3)]
    stacked = bits.planes(*[jnp.asarray(bits.pack(m)) for m in masks])
    assert stacked.shape == (3 * size, bits.layout(size)[1])
    offsets = [(a, b) for a in range(-2, 3) for b in (-2, -1, 0, 1, 2)]

    @jax.jit
    def reads(x):
        at = bits.reader(x, 2, size)
        return jnp.stack([at(a, b) for a, b in offsets])

    got = np.asarray(reads(stacked))
    for (a, b), words in zip(offsets, got):
        for i, mask in enumerate(masks):
            plane = bits.plane(jnp.asarray(words), i, size)
            np.testing.assert_array_equal(np.asarray(bits.unpack(plane)), np.roll(mask, (-a, -b), axis=(0, 1)),
                                          err_msg=f"plane {i}, offset {(a, b)}")
    r, c = jnp.asarray([0, size - 1, 3], jnp.int32), jnp.asarray([size - 1, 0, 5, 2], jnp.int32)
    picked = np.asarray(bits.bits_at(stacked, r, c, size))
    for i, mask in enumerate(masks):
        np.testing.assert_array_equal(picked[i], mask[np.ix_(np.asarray(r), np.asarray(c))])
