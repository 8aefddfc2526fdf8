"""The networks of every :class:`~jaxnav.agents.config.ModelConfig`, read from its :func:`layer_plan`.

- :class:`PlanNet`: the Flax module (``(carry, x) -> (carry, logits)``): it owns the parameter layout
  (:func:`init_params`, :func:`param_shapes`, :func:`param_count`);
- :func:`step_logits`: one step of one agent from the same parameters, each LSTM layer's gates packed (the
  rollout's hot loop, behind :func:`make_policy`);
- :func:`sequence_logits`: a batch of whole sequences at once (the training fast path), tested equal to
  stepping the policy;
- :func:`make_policy` (the packed fast step) and :func:`flax_policy` (the Flax module, its reference): the model as
  a :class:`jaxnav.sim.policy.Policy`, a pure function of ``(params, carry, obs)`` for ONE agent and ONE step.
  :func:`jaxnav.testing.networks.numpy_policy` is a plain-NumPy forward pass of every model from the same parameters.

The carry of an LSTM layer is ``(c, h)``, two f32[hidden] (Flax's order), of a GRU layer ``h``; a model's
network carry is a tuple of those, one per recurrent layer (``()`` for the MLP). Memory kinds keep
``(MemoryState, network carry)`` (:mod:`jaxnav.agents.memory`), planner kinds ``(WindowState, network carry)``
(:mod:`jaxnav.agents.planner`). A ``prior`` layer (planner kinds with ``field_prior > 0``) is one learned scalar
``gain``: ``logits - gain * features``, the features being the last 8 network inputs.
"""

from __future__ import annotations

import functools
import math

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.agents import memory as memory_lib
from jaxnav.agents import planner as planner_lib
from jaxnav.agents.config import (
    RECURRENT,
    Layer,
    ModelConfig,
    has_memory,
    input_size,
    is_planner,
    layer_plan,
    scale_obs,
)
from jaxnav.agents.lstm import lstm_layer_sequence, lstm_update, packed_lstm
from jaxnav.agents.window import empty_window
from jaxnav.sim.policy import Policy, safe
from jaxnav.sim.sensing import OBS_SIZE

# ---------------------------------------------------------------------------- the Flax module


def _act(name: str):
    return {"relu": nn.relu, "tanh": nn.tanh}[name]


class PlanNet(nn.Module):
    """The Flax module of a :func:`layer_plan`: ``(carry, x) -> (carry, logits)``, carry ``()`` without LSTMs."""

    plan: tuple[Layer, ...]
    activation: str = "tanh"
    prior_init: float = 0.0  # the prior layer's initial gain

    @nn.compact
    def __call__(self, carry, x):
        act = _act(self.activation)
        new_carry = []
        inp = x
        for layer in self.plan:
            if layer.kind == "lstm":
                layer_carry, x = nn.LSTMCell(layer.width, name=layer.name)(carry[len(new_carry)], x)
                new_carry.append(layer_carry)
            elif layer.kind == "gru":
                layer_carry, x = nn.GRUCell(layer.width, name=layer.name)(carry[len(new_carry)], x)
                new_carry.append(layer_carry)
            elif layer.kind == "prior":
                gain = self.param(layer.name, nn.initializers.constant(self.prior_init), (), jnp.float32)
                x = x - gain * inp[..., -layer.width:]
            else:
                x = nn.Dense(layer.width, name=layer.name)(x)
                x = act(x) if layer.activate else x
        return tuple(new_carry), x


def build_module(cfg: ModelConfig) -> nn.Module:
    """The Flax module of ``cfg``."""
    cfg.validate()
    return PlanNet(plan=layer_plan(cfg), activation=cfg.activation, prior_init=float(cfg.field_prior))


def net_carry_for(cfg: ModelConfig):
    """The network's part of the carry at a path start: ``()`` for the MLP, else per recurrent layer ``(c, h)``
    (LSTM) or ``h`` (GRU), f32[hidden] each."""
    zeros = jnp.zeros((cfg.hidden,), jnp.float32)
    return tuple((zeros, zeros) if layer.kind == "lstm" else zeros
                 for layer in layer_plan(cfg) if layer.kind in RECURRENT)


def init_carry_for(cfg: ModelConfig):
    """One agent's carry at a path start: :func:`net_carry_for`, and for the memory kinds
    ``(memory_lib.empty_memory, net carry)``, for the planner kinds ``(window.empty_window, net carry)``."""
    if is_planner(cfg):
        return (empty_window(cfg.window), net_carry_for(cfg))
    if has_memory(cfg):
        return (memory_lib.empty_memory(cfg.memory), net_carry_for(cfg))
    return net_carry_for(cfg)


def init_params(cfg: ModelConfig, key: jax.Array):
    """Fresh parameters of ``cfg`` (the Flax ``params`` collection) from PRNG ``key``."""
    module = build_module(cfg)
    obs = jnp.zeros((input_size(cfg),), jnp.float32)  # the scaled input the module sees
    # one compile instead of one per initializer op
    return jax.jit(module.init)(key, net_carry_for(cfg), obs)["params"]


def param_shapes(cfg: ModelConfig):
    """The parameter pytree of ``cfg`` as ``jax.ShapeDtypeStruct`` leaves (traced only, nothing computed)."""
    return jax.eval_shape(functools.partial(init_params, cfg), jax.random.key(0))


def param_count(params) -> int:
    """The number of scalars in a parameter pytree (arrays or ShapeDtypeStructs)."""
    return int(sum(math.prod(np.shape(leaf)) for leaf in jax.tree_util.tree_leaves(params)))


# ---------------------------------------------------------------------------- GRU and Dense layers


def _dense_seq(p, x):
    return x @ p["kernel"] + p["bias"]


def _gru_update(p, x, h):
    """h' of a Flax ``GRUCell`` (gates r, z, candidate n; the hidden projections of r, z have no bias)."""
    r = jax.nn.sigmoid(_dense_seq(p["ir"], x) + h @ p["hr"]["kernel"])
    z = jax.nn.sigmoid(_dense_seq(p["iz"], x) + h @ p["hz"]["kernel"])
    n = jnp.tanh(_dense_seq(p["in"], x) + r * _dense_seq(p["hn"], h))
    return (1.0 - z) * n + z * h


def _gru_layer_sequence(p, x, reset, hidden: int):
    """One GRUCell layer over a batch of sequences (``x`` f32[B, T, I], ``reset`` bool[B, T]) -> f32[B, T, hidden]."""
    zeros = jnp.zeros((x.shape[0], hidden), x.dtype)

    def step(h, inp):
        xt, r = inp
        h = _gru_update(p, xt, jnp.where(r[:, None], 0.0, h))
        return h, h

    _, hs = jax.lax.scan(step, zeros, (jnp.swapaxes(x, 0, 1), reset.T))
    return jnp.swapaxes(hs, 0, 1)


# ---------------------------------------------------------------------------- one step, whole sequences


def step_logits(cfg: ModelConfig, params, carry, obs):
    """``(carry, logits f32[8])``: one step of one agent, the fast path of ``models.make_policy``.

    The same arithmetic as the Flax module (same parameters, same :func:`layer_plan`) with each LSTM
    layer's gates packed into one input and one recurrent matmul (the rollout's hot loop). Memory kinds first
    update their map memory and append its crop to the inputs.
    """
    return step_with_memory(cfg, carry, obs, functools.partial(_plan_step, cfg, params))


def carried_features(cfg: ModelConfig, state, obs):
    """``(state, features f32[feature_size(cfg)])``: a kind with a carried state (:func:`has_memory`) senses the raw
    ``obs`` f32[11] into it: the planner kinds' window and field (their relative neighbour distances), the memory
    kinds' map memory (its crop). No parameter is involved."""
    if is_planner(cfg):
        return planner_lib.step_features(cfg.window, cfg.field_scale, state, obs)
    return memory_lib.step_features(cfg.memory, state, obs)


def step_with_memory(cfg: ModelConfig, carry, obs, net_step):
    """``(carry, logits)``: ``net_step(net carry, x)`` on the scaled ``obs``; a memory kind first updates its map
    memory (``carry[0]``) and appends the crop to ``x``, and its network carry is ``carry[1]``."""
    x = scale_obs(cfg, obs)
    if not has_memory(cfg):
        return net_step(carry, x)
    mem, features = carried_features(cfg, carry[0], obs)
    net, logits = net_step(carry[1], jnp.concatenate([x, features], axis=-1))
    return (mem, net), logits


def network_input(cfg: ModelConfig, obs):
    """f32[..., input_size(cfg)]: the network's input from ``obs`` f32[..., 11 + feature_size(cfg)], the raw
    observation with the carried state's features already appended (:func:`carried_features`)."""
    return jnp.concatenate([scale_obs(cfg, obs[..., :OBS_SIZE]), obs[..., OBS_SIZE:]], axis=-1)


def step_network(cfg: ModelConfig, params, net_carry, obs):
    """``(net carry, logits f32[8])``: the network alone, one step, on ``obs`` f32[11 + feature_size(cfg)] (the
    features given: PPO's replay reads what its rollout sensed). Equal to :func:`step_logits`'s network part."""
    return _plan_step(cfg, params, net_carry, network_input(cfg, obs))


def _plan_step(cfg: ModelConfig, params, carry, x):
    """``(net carry, logits)``: the layers of :func:`layer_plan` on the network input ``x``, one step."""
    act = _act(cfg.activation)
    new_carry = []
    inp = x
    with jax.named_scope("network"):  # names the kernels in a profile (benchmarks/kernel_profile.py)
        for layer in layer_plan(cfg):
            p = params[layer.name]
            if layer.kind == "prior":
                x = x - p * inp[..., -layer.width:]
            elif layer.kind == "lstm":
                c, h = carry[len(new_carry)]
                w_in, w_h, bias = packed_lstm(p)
                c, h = lstm_update(x @ w_in + h @ w_h + bias, c, layer.width)
                new_carry.append((c, h))
                x = h
            elif layer.kind == "gru":
                x = _gru_update(p, x, carry[len(new_carry)])
                new_carry.append(x)
            else:
                x = _dense_seq(p, x)
                x = act(x) if layer.activate else x
    return tuple(new_carry), x


def sequence_logits(cfg: ModelConfig, params, obs, reset):
    """f32[B, T, 8]: the model run along a batch of sequences, the carry reset where ``reset``.

    ``obs``: f32[B, T, 11] raw observations (planner kinds: or f32[B, T, 19], the features already appended by
    :func:`jaxnav.training.trainer.with_features`); ``reset``: bool[B, T], True where the carry goes
    back to the path-start carry before the step. Equal (to float rounding) to stepping
    ``models.make_policy``'s ``apply`` along each sequence, but several times faster on CPU: the
    memoryless layers run on all steps at once and each LSTM layer is one fused scan. Memory kinds compute
    their crop features first with one scan over the steps (no gradient), then run the network the same way.
    """
    act = _act(cfg.activation)
    x = scale_obs(cfg, obs[..., :OBS_SIZE])
    if is_planner(cfg) and obs.shape[-1] == OBS_SIZE + planner_lib.FEATURES:  # features given (trainer.with_features)
        x = jnp.concatenate([x, obs[..., OBS_SIZE:]], axis=-1)
    elif is_planner(cfg):
        x = jnp.concatenate([x, planner_lib.sequence_features(cfg.window, cfg.field_scale, obs, reset)], axis=-1)
    elif has_memory(cfg):
        x = jnp.concatenate([x, memory_lib.sequence_features(cfg.memory, obs, reset)], axis=-1)
    inp = x
    for layer in layer_plan(cfg):
        p = params[layer.name]
        if layer.kind == "prior":
            x = x - p * inp[..., -layer.width:]
        elif layer.kind == "lstm":
            x = lstm_layer_sequence(p, x, reset, layer.width)
        elif layer.kind == "gru":
            x = _gru_layer_sequence(p, x, reset, layer.width)
        else:
            x = _dense_seq(p, x)
            x = act(x) if layer.activate else x
    return x


# ---------------------------------------------------------------------------- the model as a Policy


def _policy_apply(cfg: ModelConfig, params, carry, obs, key):
    """:func:`step_logits` as a :class:`Policy` ``apply`` (a deterministic network: ``key`` unused)."""
    del key
    return step_logits(cfg, params, carry, obs)


@functools.cache
def make_policy(cfg: ModelConfig) -> Policy:
    """The :class:`Policy` of ``cfg`` (cached: one config gives one object, so jit caches hit); with
    ``cfg.safe_moves`` it owns its safety (:func:`jaxnav.sim.policy.safe`)."""
    cfg.validate()
    apply = functools.partial(_policy_apply, cfg)
    policy = Policy(name=cfg.model_key, init_carry=functools.partial(init_carry_for, cfg), apply=apply)
    return safe(policy, name=policy.name) if cfg.safe_moves else policy


def flax_policy(cfg: ModelConfig) -> Policy:
    """The same model stepped through its Flax module (``module.apply``): the reference for
    :func:`make_policy`'s packed fast path in the tests and the rollout benchmark."""
    module = build_module(cfg)

    def apply(params, carry, obs, key):
        del key  # deterministic
        return step_with_memory(cfg, carry, obs, lambda net, x: module.apply({"params": params}, net, x))

    policy = Policy(name=f"{cfg.model_key}-flax", init_carry=functools.partial(init_carry_for, cfg), apply=apply)
    return safe(policy, name=policy.name) if cfg.safe_moves else policy
