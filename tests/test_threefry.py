"""jaxnav.sim.threefry: the unrolled hash gives jax.random's bits, bit for bit."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.sim import threefry


def test_bits32_equals_jax_random_bits():
    keys = jax.random.split(jax.random.PRNGKey(7), 3000)
    got = jax.jit(jax.vmap(threefry.bits32))(keys)
    want = jax.vmap(lambda k: jax.random.bits(k, (), jnp.uint32))(keys)
    np.testing.assert_array_equal(got, want)
    typed = jax.random.split(jax.random.key(3), 300)
    np.testing.assert_array_equal(jax.vmap(threefry.bits32)(typed),
                                  jax.vmap(lambda k: jax.random.bits(k, (), jnp.uint32))(typed))


def test_fold_in_equals_jax_random_fold_in():
    keys = jax.random.split(jax.random.PRNGKey(11), 3000)
    data = jnp.arange(3000, dtype=jnp.int32) * 977 + 3
    np.testing.assert_array_equal(jax.jit(jax.vmap(threefry.fold_in))(keys, data),
                                  jax.vmap(jax.random.fold_in)(keys, data))
    big = jnp.uint32(2**31 + 5)  # the top bit set
    np.testing.assert_array_equal(threefry.fold_in(keys[0], big), jax.random.fold_in(keys[0], big))
    typed = jax.random.split(jax.random.key(5), 100)
    out = jax.vmap(threefry.fold_in)(typed, data[:100])
    assert jnp.issubdtype(out.dtype, jax.dtypes.prng_key)  # a typed key in, a typed key out
    np.testing.assert_array_equal(jax.random.key_data(out),
                                  jax.random.key_data(jax.vmap(jax.random.fold_in)(typed, data[:100])))


def test_other_key_kinds_fall_back_to_jax_random():
    rbg = jax.random.key(0, impl="rbg")
    assert int(threefry.bits32(rbg)) == int(jax.random.bits(rbg, (), jnp.uint32))
    np.testing.assert_array_equal(jax.random.key_data(threefry.fold_in(rbg, 4)),
                                  jax.random.key_data(jax.random.fold_in(rbg, 4)))


def test_the_hash_is_unrolled():
    """No while loop in the lowered program (the reason this module exists)."""
    text = jax.jit(jax.vmap(threefry.bits32)).lower(jax.random.split(jax.random.PRNGKey(0), 8)).as_text()
    assert "while" not in text and "stablehlo.xor" in text
