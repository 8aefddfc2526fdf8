"""Bit rows: a boolean ``M x M`` ring buffer held as ``M`` rows of u32 words, one bit a slot.

The knowledge window (:mod:`jaxnav.agents.window`) keeps its cell states and clauses as bit rows: slot ``(r, c)`` is
bit ``c mod w`` of word ``c // w`` of row ``r``, with ``w = min(M, 32)`` bits a word and ``M / w`` words a row
(``M`` a power of two, 16 .. 512): ``u32[M, M / w]``, a thirty-second of a byte per slot. The knowledge rules are
boolean functions of a slot and its neighbours (:mod:`jaxnav.planning.knowledge`), so on bit rows each is a few
word operations for 32 slots: a toroidal read at offset ``(a, b)`` is a roll of the rows and a rotation of the
bits (:func:`read`), a condition on slot rows times one on slot columns is a select of a packed column word
(:func:`select_rows`). Bits past ``w`` in a word (``M = 16``) are kept zero: every complement goes through
:func:`invert`.

Checked against NumPy's boolean arrays in ``tests/test_bits.py`` (every read offset, both word layouts).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

WORD = 32  # bits a u32 word
_U32 = jnp.uint32


def layout(size: int) -> tuple[int, int]:
    """``(bits a word, words a row)`` of an ``M``-slot row: ``(min(M, 32), M / that)``."""
    width = min(size, WORD)
    return width, size // width


def zeros(size: int):
    """u32[M, W]: no bit set."""
    return jnp.zeros((size, layout(size)[1]), _U32)


def _full(size: int):
    """u32[]: every bit of a word that holds slots."""
    return _U32((1 << layout(size)[0]) - 1)


def invert(x):
    """``~x`` on the slot bits only (``x`` u32[..., M, W])."""
    return ~x & _full(x.shape[-2])


def pack_columns(mask):
    """u32[..., W]: column conditions ``mask`` (bool[..., M]) as row words. Pack every condition a computation needs
    in one call (stacked): each call is a reduction, a kernel of its own."""
    size = mask.shape[-1]
    width, words = layout(size)
    weights = jnp.left_shift(_U32(1), jnp.arange(width, dtype=_U32))
    split = mask.reshape(mask.shape[:-1] + (words, width))
    return jnp.sum(jnp.where(split, weights, _U32(0)), axis=-1, dtype=_U32)


def select_rows(rows, word):
    """u32[M, W]: ``word`` (u32[W], or u32[M, W]) in every row where ``rows`` (bool[M]), else 0: a row condition
    times a column condition."""
    return jnp.where(rows[:, None], word, _U32(0))


def one_bit(size: int, col, valid):
    """u32[M, W]: in each row ``r`` the bit of column ``col[r]`` (i32[M], in ``[0, M)``) where ``valid[r]``."""
    width, words = layout(size)
    bit = jnp.left_shift(_U32(1), (col & (width - 1)).astype(_U32))
    word = jnp.arange(words, dtype=jnp.int32)[None, :] == (col // width)[:, None]
    return jnp.where(valid[:, None] & word, bit[:, None], _U32(0))


def planes(*xs):
    """u32[..., P M, W]: ``P`` bit-row arrays (u32[..., M, W] each) one above the other, so that one row copy or one
    gather serves all of them (a stack on a new axis is laid out plane-major by XLA under vmap, and then computed
    once for each layout)."""
    return jnp.concatenate(xs, axis=-2)


def plane(x, i: int, size: int):
    """u32[..., M, W]: plane ``i`` of :func:`planes` ``x`` of ``M = size`` rows each."""
    return x[..., i * size:(i + 1) * size, :]


def _columns(x, b: int, size: int):
    """``x`` (u32[..., R, W]: rows of ``M = size`` slots) with each slot read ``b`` columns on (toroidal; static
    ``|b| < 32``)."""
    if not b:
        return x
    width, words = layout(size)
    if words == 1:  # a rotation of the row's bits
        s = b % width
        return ((x >> _U32(s)) | (x << _U32(width - s))) & _full(size)
    if b > 0:  # bit j of word w <- bit j + b, carried in from the next word (the last word's from the first)
        return (x >> _U32(b)) | (jnp.roll(x, -1, axis=-1) << _U32(WORD - b))
    return (x << _U32(-b)) | (jnp.roll(x, 1, axis=-1) >> _U32(WORD + b))


def read(x, a: int, b: int):
    """u32[M, W]: ``x`` read at slot ``s + (a, b)`` for every slot ``s`` (toroidal; static ``|a| < M``,
    ``|b| < 32``). For several reads of one array use :func:`reader` (one copy for them all)."""
    return _columns(jnp.roll(x, -a, axis=-2) if a else x, b, x.shape[-2])


def reader(x, reach: int, size: int | None = None):
    """``read(a, b)``: :func:`read` of ``x`` for ``|a| <= reach``, from one copy of ``x`` with its last / first
    ``reach`` rows put above / below it (a roll a read would be a kernel each); the row slices fuse into their
    consumers. With ``size``, ``x`` is :func:`planes` of ``size`` rows each, every plane read toroidally on its own."""
    size = x.shape[-2] if size is None else size
    count = x.shape[-2] // size
    split = x.reshape(x.shape[:-2] + (count, size, x.shape[-1]))
    padded = jnp.concatenate([split[..., size - reach:, :], split, split[..., :reach, :]], axis=-2) if reach else split

    def at(a: int, b: int):
        assert abs(a) <= reach, (a, reach)
        return _columns(padded[..., reach + a: reach + a + size, :].reshape(x.shape), b, size)
    return at


def unpack(x):
    """bool[..., M, M]: the slots of bit rows ``x`` (u32[..., M, W])."""
    size = x.shape[-2]
    shifts = jnp.arange(layout(size)[0], dtype=_U32)
    return (((x[..., None] >> shifts) & _U32(1)) != 0).reshape(x.shape[:-2] + (size, size))


def spread(x):
    """u32[M, M]: each slot's word (``x`` u32[M, W]) broadcast to its columns, for a per-slot bit test
    ``spread(x) & column_bits(M)`` fused into a consumer (no unpacked copy)."""
    size = x.shape[-2]
    width, words = layout(size)
    return jnp.broadcast_to(x[..., None], x.shape + (width,)).reshape(x.shape[:-2] + (size, size))


def column_bits(size: int):
    """u32[1, M]: each slot column's bit in its word (a constant: an AND with it vectorises; a shift by a per-column
    count did not, for one agent, on XLA's CPU backend)."""
    width = layout(size)[0]
    shifts = np.arange(size, dtype=np.uint64) % np.uint64(width)
    return jnp.asarray((np.uint64(1) << shifts).astype(np.uint32)[None, :])


def bits_at(x, rows, cols, size: int | None = None):
    """bool[P, R, C]: the slots ``(rows[i], cols[j])`` of each plane of ``x`` (u32[P M, W], :func:`planes` of ``size``
    rows, or one array; one gather for all; ``rows`` i32[R], ``cols`` i32[C] in ``[0, M)``)."""
    size = x.shape[-2] if size is None else size
    width, _ = layout(size)
    split = x.reshape((x.shape[-2] // size, size, x.shape[-1]))
    words = split[:, rows][:, :, cols // width]  # u32[P, R, C]
    return ((words >> (cols & (width - 1)).astype(_U32)) & _U32(1)) != 0


def pack(mask) -> np.ndarray:
    """u32[..., M, W] (NumPy): the bit rows of ``mask`` (bool[..., M, M]); the inverse of :func:`unpack`, host side
    (tests and hand-built states)."""
    mask = np.asarray(mask, bool)
    size = mask.shape[-1]
    width, words = layout(size)
    weights = (np.uint64(1) << np.arange(width, dtype=np.uint64)).astype(np.uint32)
    split = mask.reshape(mask.shape[:-1] + (words, width))
    return np.bitwise_or.reduce(np.where(split, weights, np.uint32(0)), axis=-1).astype(np.uint32)


__all__ = ["WORD", "bits_at", "column_bits", "invert", "layout", "one_bit", "pack", "pack_columns", "plane",
           "planes", "read", "reader", "select_rows", "spread", "unpack", "zeros"]
