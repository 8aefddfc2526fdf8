"""benchmarks/kernel_profile.py's kernel attribution: each XLA kernel of a compiled program gets the agent part of
the JAX name scope it was traced in (loops and other containers left out), on a small program compiled here."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import pytest
from conftest import benchmark_module


@pytest.fixture(scope="module")
def profile():
    with benchmark_module("kernel_profile.py") as module:
        yield module


def test_kernels_get_the_part_of_their_scope(profile):
    def program(x):
        with jax.named_scope("window.sense"):
            y = jnp.sin(x) * 2.0 + 1.0
        with jax.named_scope("field.sweeps"):
            y = jax.lax.fori_loop(0, 3, lambda _, d: jnp.minimum(jnp.roll(d, 1) + 1.0, d * 0.5), y)
        return jnp.sum(jax.vmap(lambda r: jnp.tanh(r) @ r)(y.reshape(4, -1)))

    text = jax.jit(program).lower(jnp.arange(64, dtype=jnp.float32)).compile().as_text()
    parts = profile.kernel_parts(text)
    assert parts, text
    assert set(parts.values()) <= {*profile.PARTS, profile.LOOP}
    assert {"window.sense", "field.sweeps"} <= set(parts.values()), parts
    assert not any(name.startswith(("while", "tuple", "get-tuple-element", "parameter")) for name in parts), parts
    # every kernel of the loop's body is a sweep kernel
    body = [line for line in text.splitlines() if "field.sweeps" in line and "fusion(" in line]
    for line in body:
        name = line.split("=")[0].strip().removeprefix("ROOT ").lstrip("%")
        assert parts.get(name) == "field.sweeps", line
