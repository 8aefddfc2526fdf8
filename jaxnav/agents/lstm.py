"""The LSTM arithmetic of the fast paths, on a Flax ``LSTMCell``'s parameters with its four gates packed.

- :func:`packed_lstm`: the cell's eight kernels and four biases as one input, one recurrent matrix and one bias;
- :func:`lstm_gates`, :func:`lstm_update`: one step from the packed pre-activations (sigmoids via one tanh);
- :func:`lstm_layer_sequence`: one layer along a batch of sequences (the input projection as one matmul);
- :func:`lstm_scan`: one layer along time-major sequences with a hand-written backward pass (``jax.custom_vjp``).

Each equals ``flax.linen.LSTMCell`` to float rounding, and :func:`lstm_scan`'s gradient equals autodiff of
the plain scan (``tests/test_models.py``, ``tests/test_ppo.py``).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

_GATES_IN = ("ii", "if", "ig", "io")
_GATES_H = ("hi", "hf", "hg", "ho")


def packed_lstm(p):
    """A Flax ``LSTMCell``'s four gates packed: ``(w_in f32[I, 4H], w_h f32[H, 4H], bias f32[4H])``."""
    w_in = jnp.concatenate([p[k]["kernel"] for k in _GATES_IN], axis=1)
    w_h = jnp.concatenate([p[k]["kernel"] for k in _GATES_H], axis=1)
    bias = jnp.concatenate([p[k]["bias"] for k in _GATES_H])
    return w_in, w_h, bias


def lstm_update(z, c, hidden: int):
    """``(c', h')`` from the packed gate pre-activations ``z`` f32[..., 4H] (gates i, f, g, o).

    The sigmoids are computed as ``(1 + tanh(v / 2)) / 2``, so all 4H gates take a single
    tanh (XLA's CPU logistic is several times slower than its tanh); equal to
    ``flax.linen.LSTMCell`` to float rounding (the tests check it).
    """
    i, f, g, o = lstm_gates(z, hidden)
    c = f * c + i * g
    return c, o * jnp.tanh(c)


def lstm_gates(z, hidden: int):
    """``(i, f, g, o)``: the four gates of the packed pre-activations ``z`` f32[..., 4H] (sigmoids via tanh)."""
    sig = (jnp.tanh(0.5 * z[..., : 2 * hidden]) + 1.0) * 0.5
    g = jnp.tanh(z[..., 2 * hidden : 3 * hidden])
    o = (jnp.tanh(0.5 * z[..., 3 * hidden :]) + 1.0) * 0.5
    return sig[..., :hidden], sig[..., hidden:], g, o


def lstm_layer_sequence(p, x, reset, hidden: int):
    """One LSTMCell layer over a batch of sequences with the four gates fused.

    ``x``: f32[B, T, I]; ``reset``: bool[B, T]. Returns f32[B, T, hidden]. The same
    arithmetic as ``flax.linen.LSTMCell`` (same parameters), with the input projection of
    every step done as one matmul before the scan and one recurrent matmul per step.
    """
    w_in, w_h, bias = packed_lstm(p)
    z_in = jnp.einsum("bti,ij->tbj", x, w_in) + bias  # f32[T, B, 4H]
    batch = x.shape[0]
    zeros = jnp.zeros((batch, hidden), x.dtype)

    def step(carry, inp):
        c, h = carry
        z, r = inp
        c = jnp.where(r[:, None], 0.0, c)
        h = jnp.where(r[:, None], 0.0, h)
        c, h = lstm_update(z + h @ w_h, c, hidden)
        return (c, h), h

    _, hs = jax.lax.scan(step, (zeros, zeros), (z_in, reset.T))  # f32[T, B, H]
    return jnp.swapaxes(hs, 0, 1)


def _lstm_scan_forward(z, w_h, c0, h0, reset, hidden: int):
    """The forward of :func:`lstm_scan` with everything its backward needs per step."""
    def step(carry, x):
        zz, r = x
        c, h = carry
        c_in = jnp.where(r[:, None], 0.0, c)
        h_in = jnp.where(r[:, None], 0.0, h)
        i, f, u, o = lstm_gates(zz + h_in @ w_h, hidden)  # the arithmetic of lstm_update, gates kept
        c_new = f * c_in + i * u
        tc = jnp.tanh(c_new)
        h_new = o * tc
        return (c_new, h_new), (h_in, h_new, c_in, i, f, u, o, tc)

    return jax.lax.scan(step, (c0, h0), (z, reset))


@functools.partial(jax.custom_vjp, nondiff_argnums=(5,))
def lstm_scan(z, w_h, c0, h0, reset, hidden: int):
    """One LSTM layer along time-major sequences, with a hand-written backward pass.

    ``z``: f32[T, N, 4H] the input projections (``x @ w_in + bias``, gates i, f, g, o); ``w_h``: f32[H, 4H];
    ``c0``, ``h0``: f32[N, H] the carry before step 0; ``reset``: bool[T, N], the carry put back to zeros
    (the path-start carry) before step t. Returns ``(h_in, h_out)`` f32[T, N, H]: each step's incoming
    (after the reset) and outgoing hidden state. The arithmetic of :func:`lstm_update`; the gradient is
    the textbook backpropagation through time from the saved gates, with ``dW_h`` as one matmul over every
    step after the loop (tested against autodiff of the plain scan; about 1.7x faster on CPU).
    """
    _, (h_in, h_out, *_) = _lstm_scan_forward(z, w_h, c0, h0, reset, hidden)
    return h_in, h_out


def _lstm_scan_fwd(z, w_h, c0, h0, reset, hidden):
    _, saved = _lstm_scan_forward(z, w_h, c0, h0, reset, hidden)
    return (saved[0], saved[1]), (saved, w_h, reset)


def _lstm_scan_bwd(hidden, res, cotangents):
    (h_in, _, c_in, i, f, u, o, tc), w_h, reset = res
    d_in, d_out = cotangents
    w_t = w_h.T

    def step(carry, x):
        dh, dc = carry  # the gradient reaching this step's outgoing h and c from later steps
        dhi, dho, ci, ii, ff, uu, oo, tcc, r = x
        dh = dh + dho
        do = dh * tcc
        dc = dc + dh * oo * (1.0 - tcc * tcc)
        dz = jnp.concatenate([dc * uu * ii * (1.0 - ii), dc * ci * ff * (1.0 - ff), dc * ii * (1.0 - uu * uu),
                              do * oo * (1.0 - oo)], axis=-1)
        keep = ~r[:, None]  # a reset step's incoming carry was zeros, not the previous step's
        return (jnp.where(keep, dz @ w_t + dhi, 0.0), jnp.where(keep, dc * ff, 0.0)), dz

    zero = jnp.zeros_like(h_in[0])
    (dh0, dc0), dz = jax.lax.scan(step, (zero, zero), (d_in, d_out, c_in, i, f, u, o, tc, reset), reverse=True)
    d_w = h_in.reshape(-1, hidden).T @ dz.reshape(-1, 4 * hidden)  # one 2-D matmul (a 3-D einsum is slower)
    return dz, d_w, dc0, dh0, None


lstm_scan.defvjp(_lstm_scan_fwd, _lstm_scan_bwd)
