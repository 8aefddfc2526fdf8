"""The one move-from-displacement rule (jaxnav.moves.move_of_delta) and the move constants."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.errors import InputError
from jaxnav.moves import DCOL, DROW, MOVE_NAMES, MOVE_OF_DELTA, NUM_MOVES, SQRT2, move_index, move_of_delta, octile

# By hand, from the table of jaxnav/moves.py's docstring: (drow, dcol) -> move.
KNOWN = {(0, 1): 0, (1, 1): 1, (1, 0): 2, (1, -1): 3, (0, -1): 4, (-1, -1): 5, (-1, 0): 6, (-1, 1): 7,
         (0, 0): -1, (2, 0): -1, (0, -2): -1, (-2, -1): -1, (5, 5): -1, (-3, 0): -1}

# The tables this rule replaced, as they were written: sim.sensing's sign table ((0, 0) -> 0) and
# training.dagger's delta table ((0, 0) -> -1), both indexed (drow + 1) * 3 + (dcol + 1).
OLD_SIGNS = np.array([5, 6, 7, 4, 0, 0, 3, 2, 1], np.int32)
OLD_DAGGER = np.full(9, -1, np.int32)
for _k in range(NUM_MOVES):
    OLD_DAGGER[(int(DROW[_k]) + 1) * 3 + int(DCOL[_k]) + 1] = _k


@pytest.mark.parametrize("delta, move", sorted(KNOWN.items()))
def test_move_of_delta_known_answers(delta, move):
    assert int(move_of_delta(*delta)) == move
    assert int(jax.jit(lambda r, c: move_of_delta(r, c, jnp))(*delta)) == move
    if move < 0:
        with pytest.raises(InputError, match="not one of the eight moves"):
            move_index(*delta)
    else:
        assert move_index(*delta) == move


def test_move_of_delta_inverts_drow_dcol_and_names():
    assert np.array_equal(move_of_delta(DROW, DCOL), np.arange(NUM_MOVES))
    assert [MOVE_NAMES[k] for k in move_of_delta(np.array([-1, 1]), np.array([0, 1]))] == ["N", "SE"]


def test_move_of_delta_equals_the_old_tables():
    drow, dcol = np.divmod(np.arange(9), 3)
    drow, dcol = drow - 1, dcol - 1
    got = move_of_delta(drow, dcol)
    assert got.dtype == np.int32
    np.testing.assert_array_equal(got, OLD_DAGGER)
    np.testing.assert_array_equal(np.maximum(got, 0), OLD_SIGNS)
    np.testing.assert_array_equal(MOVE_OF_DELTA.reshape(-1), OLD_DAGGER)


def _slow_move(drow: int, dcol: int) -> int:
    """The obvious reference: the move whose (DROW, DCOL) is the displacement, else -1."""
    return next((k for k in range(NUM_MOVES) if DROW[k] == drow and DCOL[k] == dcol), -1)


def test_move_of_delta_numpy_and_jax_equal_the_slow_rule_on_a_grid():
    drow, dcol = np.meshgrid(np.arange(-3, 4), np.arange(-3, 4), indexing="ij")
    want = np.vectorize(_slow_move, otypes=[np.int32])(drow, dcol)
    assert (want >= 0).sum() == NUM_MOVES
    np.testing.assert_array_equal(move_of_delta(drow, dcol), want)
    got = jax.jit(lambda r, c: move_of_delta(r, c, jnp))(jnp.asarray(drow, jnp.int32), jnp.asarray(dcol, jnp.int32))
    assert got.dtype == jnp.int32
    np.testing.assert_array_equal(np.asarray(got), want)


def test_octile_known_answers_and_the_slow_twin():
    from jaxnav.testing.paths import octile_heuristic

    assert octile(0, 0, 0, 0) == 0.0
    assert octile(2, 3, 2, 7) == 4.0
    assert octile(0, 0, 3, 3) == 3 * SQRT2
    assert octile(5, 1, 1, 2) == 3.0 + SQRT2
    rng = np.random.default_rng(0)
    for r, c, gr, gc in rng.integers(-50, 50, size=(200, 4)):
        assert octile(int(r), int(c), int(gr), int(gc)) == octile_heuristic((r, c), (gr, gc))
