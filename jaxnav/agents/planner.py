"""The planner agent's inputs: the free-space field's eight neighbour distances, read from the window in its carry.

A ``planner-*`` model (:mod:`jaxnav.agents.config`) keeps a :class:`~jaxnav.agents.window.WindowState` in its carry
beside the network's: each step the window senses the observation and the field is repaired by ``window.sweeps``
sweeps (:func:`jaxnav.agents.field.step`); the network then sees, beside its usual scaled inputs, for each move
``k`` how much longer the free-space path through that neighbour is than the best one::

    f_k = min(d_k - min_j d_j, field_scale) / field_scale  in [0, 1]   (1 where d_k is inf: known illegal / no path)

``d`` = :func:`jaxnav.agents.field.neighbour_distances`. ``f_k = 0`` marks the free-space planner's moves (the
device teacher's, :func:`jaxnav.agents.field.field_move`), so the cheapest use needs no weights at all; with
``field_prior > 0`` the model also adds ``-gain * f`` to its logits (one learned scalar ``gain``, initialised to
``field_prior``): an untrained agent is then already the free-space planner and training learns the corrections
(where the free-space assumption is wrong: dead ends, doors). The features are a fixed function of the
observation history: no gradient flows through them (:func:`sequence_features`).

State per agent: the window's ``4 M^2 + 12 M (M / w) + 8`` bytes (4,488 B at M = 32) plus the network's carry.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxnav.agents import field as field_lib
from jaxnav.agents.window import WindowConfig, WindowState, empty_window
from jaxnav.moves import NUM_MOVES
from jaxnav.sim.policy import restart_where

FEATURES = NUM_MOVES  # one input per move


def relative_distances(dist, scale: float):
    """f32[..., 8] in [0, 1]: ``min(d_k - min d, scale) / scale`` of neighbour distances ``dist`` f32[..., 8], 1 where
    ``d_k`` is inf (and everywhere when none is finite)."""
    best = jnp.min(dist, axis=-1, keepdims=True)
    finite = jnp.isfinite(dist)
    rel = jnp.where(finite, dist - jnp.where(jnp.isfinite(best), best, 0.0), scale)
    return (jnp.minimum(rel, jnp.float32(scale)) / jnp.float32(scale)).astype(jnp.float32)


def step_features(window: WindowConfig, scale: float, state: WindowState, obs):
    """``(state, features f32[8])``: sense ``obs`` (f32[11], raw), sweep the field, read the relative distances."""
    state = field_lib.step(window, state, obs)
    return state, relative_distances(field_lib.neighbour_distances(state), scale)


def sequence_features(window: WindowConfig, scale: float, obs, reset):
    """f32[B, T, 8]: the features along a batch of sequences (``obs`` f32[B, T, 11], ``reset`` bool[B, T], the window
    emptied before each step where ``reset``); no gradient flows through them."""
    empty = empty_window(window)

    def one(obs_seq, reset_seq):
        def body(state, x):
            o, r = x
            return step_features(window, scale, restart_where(r, empty, state), o)

        return jax.lax.scan(body, empty, (obs_seq, reset_seq))[1]

    return jax.lax.stop_gradient(jax.vmap(one)(jnp.asarray(obs, jnp.float32), jnp.asarray(reset, bool)))


__all__ = ["FEATURES", "relative_distances", "sequence_features", "step_features"]
