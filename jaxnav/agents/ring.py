"""Ring-buffer geometry shared by the two levels of the planner's memory (:mod:`jaxnav.agents.window`, the fine
cells, and :mod:`jaxnav.agents.coarse`, the blocks): an ``M x M`` toroidal buffer whose slot ``q mod M`` holds the
goal-relative cell (block) ``q`` while ``q`` lies within ``[-M/2, M/2 - 1]`` of the centre, so a move never copies
the buffer.

The reads are shaped for XLA's CPU backend (module docstring of :mod:`jaxnav.agents.window`): a toroidal read copies
whole wrap rows once and reads the rows flat; ``x mod M`` is ``x & (M - 1)`` for the power-of-two sizes.
"""

from __future__ import annotations

import jax.numpy as jnp


def slot_offsets(size: int, centre):
    """``(row i32[M], col i32[M])``: the offset from ``centre`` (i32[2]) of the cell in each slot row / column,
    in ``[-M/2, M/2 - 1]``."""
    half = size // 2
    idx = jnp.arange(size, dtype=jnp.int32)
    if size & (size - 1) == 0:  # the window's sizes: x mod M is x & (M - 1) (two's complement), one operation where
        mask = jnp.int32(size - 1)  # XLA recomputes these in every slot it fuses them into
        return ((idx - centre[0] + half) & mask) - half, ((idx - centre[1] + half) & mask) - half
    return (jnp.mod(idx - centre[0] + half, size) - half, jnp.mod(idx - centre[1] + half, size) - half)


def wrap_reader(x, reach: int):
    """``read(a, b)``: ``x`` [M, M] read at slot ``s + (a, b)`` for every slot ``s`` (toroidal, ``|a|, |b| <= reach``).

    ``x`` gets its last / first ``reach + 1`` rows copied above / below it (the ring's row wrap: one concatenation
    of whole rows) and is then viewed flat (row-major). A read is the static slice at flat offset ``a M + b`` from
    each slot, which is the slot ``s + (a, b)`` (rows wrap through the padding) except in the ``|b|`` columns where
    the column ``s + b`` leaves ``[0, M)``: there the slice one row (``M``) nearer is selected. XLA fuses the slices
    and selects into their consumers as plain offsets; a 2-D wrap pad took two element-by-element passes, and
    ``jnp.roll``'s concatenations are slower still."""
    m0, m1 = x.shape
    rows = reach + 1
    start, n = rows * m1, m0 * m1
    flat = jnp.concatenate([x[m0 - rows:], x, x[:rows]]).reshape((m0 + 2 * rows) * m1)
    col = jnp.arange(m1, dtype=jnp.int32)

    def at(offset: int):
        return flat[start + offset: start + offset + n].reshape(m0, m1)

    def read(a: int, b: int):
        out = at(a * m1 + b)
        if b > 0:
            out = jnp.where((col >= m1 - b)[None, :], at(a * m1 + b - m1), out)
        elif b < 0:
            out = jnp.where((col < -b)[None, :], at(a * m1 + b + m1), out)
        return out
    return read


def inside_window(orow, ocol, a: int, b: int, half: int):
    """bool[M, M]: whether the cell at offset (a, b) from each slot's cell lies inside the window."""
    r, c = orow + a, ocol + b
    return ((r >= -half) & (r < half))[:, None] & ((c >= -half) & (c < half))[None, :]


__all__ = ["inside_window", "slot_offsets", "wrap_reader"]
