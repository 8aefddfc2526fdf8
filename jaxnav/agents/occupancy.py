"""Occupancy anticipation: for every cell of the knowledge window, the probability that it is blocked, from what the
window holds around it (a prior that can see tens of cells, where the 3 x 3 cost map sees one).

The learned cost map (:func:`jaxnav.agents.field.cost_map`) prices an unknown cell by its eight neighbours; a maze's
dead end or a room's door is tens of cells away. :class:`OccupancyNet` is a small convolutional network over the
window in map order (:func:`map_order`): a one-hot of the cell states (unknown / free / blocked), ``len(dilations)``
3 x 3 convolutions with those dilations and ReLU (receptive field ``1 + 2 sum(dilations)`` cells: 31 by default), and a
1 x 1 output, the logit of "blocked" for every cell. Zero padding: past the window's edge nothing is known.

It is trained by supervised learning on the windows that the free-space planner's walks leave on the training maps,
whose truth is known (:mod:`jaxnav.training.occupancy`); only the unknown cells count (the others are given). Its
baselines, fitted on the same windows: :func:`features_logit`, a logistic regression on the cost map's own features
(:data:`jaxnav.agents.window.COST_FEATURES`, the same 3 x 3 receptive field, 5 weights), and the fill rate (one
constant). Everything is one window, one agent (vmap it); shapes in each docstring.
"""

from __future__ import annotations

import dataclasses
import functools

import flax.linen as nn
import jax
import jax.numpy as jnp

from jaxnav.agents.window import BLOCKED, UNKNOWN, WindowConfig, WindowState
from jaxnav.errors import ConfigError
from jaxnav.sim.bank import MapBank, is_free


@dataclasses.dataclass(frozen=True)
class OccupancyConfig:
    """Static settings of the occupancy network (hashable)."""

    channels: int = 8  # feature maps of every hidden convolution
    dilations: tuple[int, ...] = (1, 2, 4, 8)  # one 3 x 3 convolution per entry; receptive field 1 + 2 sum

    def validate(self) -> OccupancyConfig:
        if isinstance(self.channels, bool) or not isinstance(self.channels, int) or not 1 <= self.channels <= 256:
            raise ConfigError(f"occupancy.channels must be an integer in 1..256, got {self.channels!r}")
        d = self.dilations
        if not isinstance(d, tuple) or not 1 <= len(d) <= 8 or not all(
                isinstance(x, int) and not isinstance(x, bool) and 1 <= x <= 64 for x in d):
            raise ConfigError(f"occupancy.dilations must be 1 to 8 integers in 1..64, got {d!r}")
        return self

    @property
    def receptive_field(self) -> int:
        """Cells a side that one output sees."""
        return 1 + 2 * sum(self.dilations)


class OccupancyNet(nn.Module):
    """``cells`` u8[..., M, M] (window cell states in map order) -> f32[..., M, M]: the logit that each cell is
    blocked."""

    channels: int = 8
    dilations: tuple[int, ...] = (1, 2, 4, 8)

    @nn.compact
    def __call__(self, cells):
        x = jax.nn.one_hot(cells, 3, dtype=jnp.float32)
        for d in self.dilations:
            x = nn.relu(nn.Conv(self.channels, (3, 3), kernel_dilation=(d, d), padding="SAME")(x))
        return nn.Conv(1, (1, 1))(x)[..., 0]


def make_net(cfg: OccupancyConfig) -> OccupancyNet:
    """The network of ``cfg`` (validated)."""
    cfg.validate()
    return OccupancyNet(channels=cfg.channels, dilations=cfg.dilations)


def num_weights(params) -> int:
    """The number of weights of a parameter tree."""
    return int(sum(x.size for x in jax.tree_util.tree_leaves(params)))


def map_order(state: WindowState, x=None):
    """``x`` [M, M] (default the window's ``cell`` u8[M, M], ring layout) re-laid so that ``[i, j]`` is the cell at
    offset ``(i - M/2, j - M/2)`` from the agent (the JAX twin of :func:`jaxnav.agents.window.unrolled`)."""
    x = state.cell if x is None else x
    m = x.shape[0]
    rows = jnp.mod(state.centre[0] - m // 2 + jnp.arange(m), m)
    cols = jnp.mod(state.centre[1] - m // 2 + jnp.arange(m), m)
    return x[rows[:, None], cols[None, :]]


def ring_order(state: WindowState, x):
    """``x`` [M, M] in map order (:func:`map_order`) put back into the window's ring layout (its inverse)."""
    m = x.shape[0]
    rows = jnp.mod(jnp.arange(m) - state.centre[0] + m // 2, m)
    cols = jnp.mod(jnp.arange(m) - state.centre[1] + m // 2, m)
    return x[rows[:, None], cols[None, :]]


def prior_weight(net: OccupancyNet, params, state: WindowState, price: float):
    """f32[M, M] (ring layout): the step-cost weight of every slot under the occupancy prior: ``1 + price * p`` on
    unknown cells (``p`` the network's probability that the cell is blocked: an expected extra cost), 1 elsewhere,
    clipped to the field's ``[W_MIN, W_MAX]``."""
    from jaxnav.agents.field import W_MAX, W_MIN

    p = ring_order(state, jax.nn.sigmoid(net.apply(params, map_order(state))))
    w = jnp.clip(1.0 + jnp.float32(price) * p, jnp.float32(W_MIN), jnp.float32(W_MAX))
    return jnp.where(state.cell == UNKNOWN, w, jnp.float32(1.0))


@functools.cache
def prior_field_policy(window: WindowConfig, cfg: OccupancyConfig, price: float):
    """The free-space planner on ``window`` with unknown cells priced by the occupancy prior
    (:func:`prior_weight`), as a :class:`~jaxnav.sim.policy.Policy` whose parameters are the network's; the logits
    are the field's (:func:`jaxnav.agents.field.field_logits`). One network call a step. Cached (one object per
    settings: the rollout's jit cache hits)."""
    from jaxnav.agents import field as field_lib
    from jaxnav.agents.window import empty_window
    from jaxnav.sim.policy import Policy

    window.validate()
    net = make_net(cfg)
    if window.unknown_cost:
        raise ConfigError("window.unknown_cost must be empty under the occupancy prior (it prices unknown cells)")

    def apply(params, carry, obs, key):
        state = field_lib.observe_step(window, carry, obs)
        state = field_lib.relax(window, state, weight=prior_weight(net, params, state, price))
        return state, field_lib.field_logits(state)

    name = f"{field_lib.field_name(window)}-occupancy{price:g}"
    return Policy(name=name, init_carry=lambda: empty_window(window), apply=apply)


def truth(bank: MapBank, map_index, pos, m: int):
    """bool[M, M]: whether the cell at offset ``(i - M/2, j - M/2)`` from ``pos`` (i32[2], the agent's cell) in map
    ``map_index`` is blocked (a cell off the map counts as blocked, as the window's rules have it)."""
    off = jnp.arange(m, dtype=jnp.int32) - m // 2
    rows = pos[0] + off[:, None] + jnp.zeros((1, m), jnp.int32)
    cols = pos[1] + off[None, :] + jnp.zeros((m, 1), jnp.int32)
    cells = jnp.stack([rows, cols], axis=-1)  # i32[M, M, 2]
    return ~jax.vmap(jax.vmap(lambda p: is_free(bank, map_index, p)))(cells)


def cost_feature_stack(cfg: WindowConfig, state: WindowState):
    """f32[M, M, 4]: the cost map's four features of every cell (:func:`jaxnav.agents.field.cost_features`: known
    blocked sides, blocked corners, free sides, free corners), map order."""
    from jaxnav.agents.field import cost_features

    return jnp.stack([map_order(state, f) for f in cost_features(cfg, state)], axis=-1)


def map_features(cells):
    """f32[..., M, M, 4]: :func:`cost_feature_stack` computed from the map-order cells u8[..., M, M] alone (the
    known-blocked sides, blocked corners, free sides and free corners among each cell's neighbours inside the
    window: a zero pad, UNKNOWN, counts as neither)."""
    from jaxnav.agents.window import FREE

    m = cells.shape[-1]
    pad = [(0, 0)] * (cells.ndim - 2) + [(1, 1), (1, 1)]
    padded = jnp.pad(cells, pad)  # UNKNOWN = 0 around the window
    counts = [0.0, 0.0, 0.0, 0.0]
    for a in (-1, 0, 1):
        for b in (-1, 0, 1):
            if a == b == 0:
                continue
            v = padded[..., 1 + a: 1 + a + m, 1 + b: 1 + b + m]
            corner = 1 if a and b else 0
            counts[corner] = counts[corner] + (v == BLOCKED).astype(jnp.float32)
            counts[2 + corner] = counts[2 + corner] + (v == FREE).astype(jnp.float32)
    return jnp.stack(counts, axis=-1)


def features_logit(theta, feats):
    """f32[...]: the 5-weight baseline's logit ``theta[0] + theta[1:] . feats`` (``theta`` f32[5], ``feats``
    f32[..., 4])."""
    return theta[0] + jnp.tensordot(feats, theta[1:], axes=1)


def unknown_mask(cells):
    """bool[...]: the cells the prior has to guess (UNKNOWN)."""
    return cells == UNKNOWN


__all__ = ["BLOCKED", "OccupancyConfig", "OccupancyNet", "cost_feature_stack", "features_logit", "make_net",
           "map_features", "map_order", "num_weights", "prior_field_policy", "prior_weight", "ring_order",
           "truth", "unknown_mask"]
