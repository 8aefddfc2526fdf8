"""The paper's LSTM, its deep variants (Figure 3) and the MLP baseline (Figure 7) as :class:`Policy` objects.

Every model is a pure function of ``(params, carry, obs)`` for ONE agent and ONE step, wrapped as a
:class:`jaxnav.sim.policy.Policy` by :func:`make_policy` (the packed fast step) or :func:`flax_policy` (the
Flax module, its reference). The kinds (``ModelConfig.kind``):

- ``lstm``           Figure 6: ``LSTMCell(12)`` on the 11 inputs, ``Dense(8)``: 1,256 parameters;
- ``lstm-deep-in``   Dense layer(s) (``deep_dense`` widths) before the LSTM;
- ``lstm-deep-out``  Dense layer(s) after the LSTM, before ``Dense(8)``;
- ``lstm-stack``     ``stack_layers`` LSTM layers of ``hidden`` cells, then ``Dense(8)``;
- ``gru``, ``gru-stack``: the same with ``GRUCell`` layers (carry ``h`` per layer);
- ``mlp``            11-110-80-40-8 (``mlp_hidden``): 13,768 parameters, no memory (carry ``()``);
- ``memory-lstm``, ``memory-gru``, ``memory-mlp``: the ``lstm`` / ``gru`` / ``mlp`` layers fed, beside the
  scaled inputs, an egocentric crop of a map memory kept in the carry (:mod:`jaxnav.agents.memory`,
  settings ``memory``); the carry is ``(MemoryState, the network's carry)``;
- ``planner-lstm``, ``planner-gru``, ``planner-mlp``: the same layers fed the free-space field's relative
  neighbour distances from a knowledge window kept in the carry (:mod:`jaxnav.agents.planner`, settings
  ``window``, ``field_scale``, ``field_prior``); the carry is ``(WindowState, the network's carry)``.

The pieces live by concern: :mod:`jaxnav.agents.config` (the config, the kinds' layer plans, the input
scaling), :mod:`jaxnav.agents.networks` (the Flax module, the parameters, the fast step and the sequence pass),
:mod:`jaxnav.agents.lstm` (the packed LSTM arithmetic and the fused scan with its hand-written backward).
Their public names are re-exported here, so ``from jaxnav.agents.models import X`` keeps working.
:func:`jaxnav.reference.numpy_policy` is a plain-NumPy forward pass of every model from the same parameters,
used by the sequential reference rollout and tested equal.
"""

from __future__ import annotations

import functools

from jaxnav.agents.config import (
    ACTIVATIONS,
    EXTRA_INPUTS,
    MEMORY_KINDS,
    MODEL_KINDS,
    MODEL_PLANS,
    PLANNER_KINDS,
    PREV_ENCODINGS,
    RANGE_TRANSFORMS,
    RECURRENT,
    Layer,
    ModelConfig,
    feature_size,
    has_memory,
    input_size,
    is_planner,
    layer_plan,
    scale_obs,
    scale_obs_np,
    scaled_size,
)
from jaxnav.agents.lstm import lstm_gates, lstm_layer_sequence, lstm_scan, lstm_update, packed_lstm
from jaxnav.agents.networks import (
    PlanNet,
    build_module,
    carried_features,
    init_carry_for,
    init_params,
    net_carry_for,
    network_input,
    param_count,
    param_shapes,
    sequence_logits,
    step_logits,
    step_network,
    step_with_memory,
)
from jaxnav.sim.policy import Policy

__all__ = [
    "ACTIVATIONS", "EXTRA_INPUTS", "MEMORY_KINDS", "MODEL_KINDS", "MODEL_PLANS", "PLANNER_KINDS", "PREV_ENCODINGS",
    "RANGE_TRANSFORMS",
    "RECURRENT", "Layer", "ModelConfig", "PlanNet", "build_module", "carried_features", "feature_size", "flax_policy",
    "has_memory",
    "init_carry_for", "is_planner",
    "init_params", "input_size", "layer_plan", "lstm_gates", "lstm_layer_sequence", "lstm_scan", "lstm_update",
    "make_policy", "net_carry_for", "network_input", "packed_lstm", "param_count", "param_shapes", "scale_obs",
    "scale_obs_np", "scaled_size", "sequence_logits", "step_logits", "step_network", "step_with_memory",
]


def _policy_apply(cfg: ModelConfig, params, carry, obs, key):
    """:func:`step_logits` as a :class:`Policy` ``apply`` (a deterministic network: ``key`` unused)."""
    del key
    return step_logits(cfg, params, carry, obs)


@functools.cache
def make_policy(cfg: ModelConfig) -> Policy:
    """The :class:`Policy` of ``cfg`` (cached: one config gives one object, so jit caches hit)."""
    cfg.validate()
    apply = functools.partial(_policy_apply, cfg)
    return Policy(name=cfg.model_key, init_carry=functools.partial(init_carry_for, cfg), apply=apply)


def flax_policy(cfg: ModelConfig) -> Policy:
    """The same model stepped through its Flax module (``module.apply``): the reference for
    :func:`make_policy`'s packed fast path in the tests and the rollout benchmark."""
    module = build_module(cfg)

    def apply(params, carry, obs, key):
        del key  # deterministic
        return step_with_memory(cfg, carry, obs, lambda net, x: module.apply({"params": params}, net, x))

    return Policy(name=f"{cfg.model_key}-flax", init_carry=functools.partial(init_carry_for, cfg), apply=apply)
