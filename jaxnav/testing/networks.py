"""The networks in plain NumPy: the dense, LSTM and GRU cells and :func:`numpy_policy`, a forward pass of every
model from the same parameters as the Flax one."""

from __future__ import annotations

import numpy as np

from jaxnav.testing.memory import NumpyMemory
from jaxnav.testing.window import NumpyFieldPlanner


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def _dense_np(p, x: np.ndarray) -> np.ndarray:
    y = x @ p["kernel"]
    return y + p["bias"] if "bias" in p else y


def _lstm_np(p, carry, x: np.ndarray):
    c, h = carry
    i = _sigmoid(_dense_np(p["ii"], x) + _dense_np(p["hi"], h))
    f = _sigmoid(_dense_np(p["if"], x) + _dense_np(p["hf"], h))
    g = np.tanh(_dense_np(p["ig"], x) + _dense_np(p["hg"], h))
    o = _sigmoid(_dense_np(p["io"], x) + _dense_np(p["ho"], h))
    new_c = f * c + i * g
    new_h = o * np.tanh(new_c)
    return (new_c, new_h), new_h



def _gru_np(p, h, x):
    """One Flax ``GRUCell`` step in NumPy: h'."""

    def sig(v):
        return 1.0 / (1.0 + np.exp(-v))

    r = sig(_dense_np(p["ir"], x) + h @ p["hr"]["kernel"])
    z = sig(_dense_np(p["iz"], x) + h @ p["hz"]["kernel"])
    n = np.tanh(_dense_np(p["in"], x) + r * _dense_np(p["hn"], h))
    return ((1.0 - z) * n + z * h).astype(np.float32)


def numpy_policy(cfg, params):
    """``(init_carry, apply_np)``: a plain-NumPy forward pass of ``cfg`` (a ModelConfig) with ``params``.

    ``apply_np(carry, obs f32[11]) -> (carry, logits f32[8])`` for one agent and one step, equal (to float
    rounding) to :func:`jaxnav.agents.networks.make_policy`'s ``apply`` (``safe_moves`` included), read from the same
    :func:`~jaxnav.agents.config.layer_plan`; the carry has the Flax structure, as NumPy arrays.
    """
    import jax

    from jaxnav.agents.config import layer_plan, scale_obs_np

    cfg.validate()
    p = jax.tree_util.tree_map(lambda a: np.asarray(a, np.float32), params)
    act = {"relu": lambda x: np.maximum(x, 0.0), "tanh": np.tanh}[cfg.activation]
    plan = layer_plan(cfg)

    memory = cfg.kind.startswith("memory-")
    planner = cfg.kind.startswith("planner-")

    def init_net():
        zeros = np.zeros((cfg.hidden,), np.float32)
        return tuple((zeros, zeros) if layer.kind == "lstm" else zeros
                     for layer in plan if layer.kind in ("lstm", "gru"))

    def init_carry():
        if planner:
            w = cfg.window
            return (NumpyFieldPlanner(w.size, w.sweeps, w.border, w.unknown_cost, w.coarse), init_net())
        if memory:
            m = cfg.memory
            return (NumpyMemory(m.grid, m.crop, m.radius, m.visit_cap, m.goal_channel), init_net())
        return init_net()

    def apply_np(carry, obs):
        carry, logits = apply_model(carry, obs)
        if cfg.safe_moves:  # the agent's own safety: a move its ranges show illegal (range 0) gets the masking logit
            own = np.asarray(obs[:8]) > 0
            if own.any():
                logits = np.where(own, logits, np.float32(-1e9)).astype(np.float32)
        return carry, logits

    def apply_model(carry, obs):
        x = scale_obs_np(cfg, obs)
        if planner:  # the window and field are updated in place, as the memory is
            carry[0].step(obs)
            near = carry[0].neighbour_distances()
            finite = np.isfinite(near)
            best = near[finite].min() if finite.any() else np.float32(0)
            rel = np.where(finite, near - best, np.float32(cfg.field_scale))
            features = (np.minimum(rel, np.float32(cfg.field_scale)) / np.float32(cfg.field_scale)).astype(np.float32)
            net, logits = apply_net(carry[1], np.concatenate([x, features]).astype(np.float32))
            return (carry[0], net), logits
        if memory:  # the memory object is updated in place (the carry is never reused by the caller)
            carry[0].update(obs)
            x = np.concatenate([x, carry[0].read(obs)]).astype(np.float32)
            net, logits = apply_net(carry[1], x)
            return (carry[0], net), logits
        return apply_net(carry, x)

    def apply_net(carry, x):
        new_carry = []
        inp = x
        for layer in plan:
            if layer.kind == "prior":
                x = (x - p[layer.name] * inp[-layer.width:]).astype(np.float32)
            elif layer.kind == "lstm":
                layer_carry, x = _lstm_np(p[layer.name], carry[len(new_carry)], x)
                new_carry.append(layer_carry)
            elif layer.kind == "gru":
                x = _gru_np(p[layer.name], carry[len(new_carry)], x)
                new_carry.append(x)
            else:
                x = _dense_np(p[layer.name], x)
                x = act(x) if layer.activate else x
        return tuple(new_carry), x.astype(np.float32)

    return init_carry, apply_np
