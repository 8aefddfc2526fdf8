"""JAX's Threefry-2x32 draws, unrolled: the same bits as ``jax.random``, without its while loop on CPU.

On CPU, JAX lowers its ``threefry2x32`` hash as a 5-iteration ``fori_loop`` (rolled, to keep compile
times short; the GPU lowering is unrolled). The functions here are the same hash written out (20 rounds of
add, rotate, xor on ``uint32``), so XLA fuses it with its neighbours like any elementwise code; tests check
them bit for bit against ``jax.random`` on thousands of keys.

Where it helps is measured, not assumed (``benchmarks/env.py --ablations``, 1 device): the environment
benchmark's per-env, per-step keys (two ``fold_in`` a step) made with :func:`fold_in` ran the whole program
at 3.90 M env steps/s against 2.98 M with ``jax.random.fold_in`` (medians of 7, same process). For the
environment's own reset draw (one block) and for the rollout's per-agent keys no consistent gain was measured,
so those keep ``jax.random``.

They take a raw key (``u32[2]``, as ``jax.random.PRNGKey`` makes) or a typed threefry key
(``jax.random.key``); for any other key (another PRNG implementation, or
``jax_threefry_partitionable`` off, where ``jax.random.bits`` orders its counters differently) they
call ``jax.random`` itself, so the numbers are always ``jax.random``'s.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = np.uint32(0x1BD11BDA)


def _rotl(x, r: int):
    return (x << jnp.uint32(r)) | (x >> jnp.uint32(32 - r))


def hash2x32(k1, k2, x1, x2):
    """``(y1, y2)``: Threefry-2x32 (20 rounds) of the counter ``(x1, x2)`` under the key ``(k1, k2)`` (u32 arrays of
    one shape; JAX's ``threefry2x32_p``, unrolled)."""
    ks = (k1, k2, k1 ^ k2 ^ _PARITY)
    x1, x2 = x1 + ks[0], x2 + ks[1]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x1 = x1 + x2
            x2 = _rotl(x2, r) ^ x1
        x1 = x1 + ks[(i + 1) % 3]
        x2 = x2 + ks[(i + 2) % 3] + jnp.uint32(i + 1)
    return x1, x2


def _words(key):
    """u32[2] of ONE ``key`` when the unrolled hash gives ``jax.random``'s numbers for it, else None."""
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        if str(jax.random.key_impl(key)) != "threefry2x32":
            return None
        key = jax.random.key_data(key)
    elif jax.config.jax_default_prng_impl != "threefry2x32":
        return None
    if key.dtype != jnp.uint32 or key.shape != (2,) or not jax.config.jax_threefry_partitionable:
        return None
    return key


def bits32(key):
    """u32[]: ``jax.random.bits(key, (), jnp.uint32)`` of ONE key (vmap for a batch)."""
    words = _words(key)
    if words is None:
        return jax.random.bits(key, (), jnp.uint32)
    y1, y2 = hash2x32(words[0], words[1], jnp.uint32(0), jnp.uint32(0))
    return y1 ^ y2


def fold_in(key, data):
    """``jax.random.fold_in(key, data)`` of ONE key (``data``: a 32-bit integer), of the same kind as ``key`` (raw
    words for a raw key, a typed key for a typed one)."""
    words = _words(key)
    if words is None:
        return jax.random.fold_in(key, data)
    y1, y2 = hash2x32(words[0], words[1], jnp.uint32(0), jnp.asarray(data).astype(jnp.uint32))
    out = jnp.stack([y1, y2])
    return jax.random.wrap_key_data(out, impl="threefry2x32") if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) \
        else out


__all__ = ["bits32", "fold_in", "hash2x32"]
