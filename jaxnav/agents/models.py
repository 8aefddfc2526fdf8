"""The paper's LSTM, its deep variants (Figure 3) and the MLP baseline (Figure 7), in Flax.

Every model is a pure function of ``(params, carry, obs)`` for ONE agent and ONE step, wrapped
as a :class:`jaxnav.sim.policy.Policy` by :func:`make_policy`:

- ``lstm``           Figure 6: ``LSTMCell(12)`` on the 11 inputs, ``Dense(8)``: 1,256 parameters;
- ``lstm-deep-in``   Dense layer(s) (``deep_dense`` widths) before the LSTM;
- ``lstm-deep-out``  Dense layer(s) after the LSTM, before ``Dense(8)``;
- ``lstm-stack``     ``stack_layers`` LSTM layers of ``hidden`` cells, then ``Dense(8)``;
- ``mlp``            11-110-80-40-8 (``mlp_hidden``): 13,768 parameters, no memory (carry ``()``);
- ``memory-lstm``, ``memory-gru``, ``memory-mlp``: the ``lstm`` / ``gru`` / ``mlp`` layers fed, beside the
  scaled inputs, an egocentric crop of a map memory kept in the carry (:mod:`jaxnav.agents.memory`,
  settings ``memory``); the carry is ``(MemoryState, the network's carry)``.

The raw observation of :func:`jaxnav.sim.sensing.observe` goes in; each model first applies the
same fixed, parameter-free input scaling (:func:`scale_obs`): ranges capped at ``range_cap``
and divided by it, angle / pi, distance capped at ``distance_cap`` and divided by it, previous
action / 7. The cap matters: ranges on the Dragon Age maps run far past anything in the
training mazes, and a capped input keeps them inside the trained range.

The carry of an LSTM layer is ``(c, h)``, two f32[hidden] (Flax's order); a stack's carry is a
tuple of those, one per layer. :func:`numpy_policy` is a plain-NumPy forward pass of every
model from the same parameters, used by the sequential reference rollout and tested equal.
:func:`sequence_logits` runs a batch of whole sequences at once (the training fast path),
tested equal to stepping the policy.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.agents import memory as memory_lib
from jaxnav.agents.memory import MemoryConfig
from jaxnav.errors import InputError
from jaxnav.moves import NUM_MOVES
from jaxnav.sim.policy import Policy
from jaxnav.sim.sensing import ANGLE, DISTANCE, OBS_SIZE, PREV_ACTION, RANGE_SLICE

ACTIVATIONS = ("relu", "tanh")
RANGE_TRANSFORMS = ("linear", "log")
PREV_ENCODINGS = ("index", "angle", "none")
# Optional inputs appended after the 11 scaled ones (ModelConfig.extra_inputs), name -> width:
# goal-sincos: sin, cos of the goal angle; goal-rel-prev: sin, cos of (goal angle - previous move's angle);
# distance-bounded: d / (d + distance_scale) in [0, 1) (no cap); prev-onehot: the previous move one-hot (8).
EXTRA_INPUTS = {"goal-sincos": 2, "goal-rel-prev": 2, "distance-bounded": 1, "prev-onehot": NUM_MOVES}


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """Static settings of one model (hashable: tuples, not lists)."""

    kind: str = "lstm"  # one of MODEL_KINDS
    name: str = ""  # key of the model in a run; "" means the kind
    hidden: int = 12  # LSTM cells per layer
    stack_layers: int = 2  # lstm-stack: number of LSTM layers
    deep_dense: tuple[int, ...] = (24,)  # lstm-deep-in / lstm-deep-out: widths of the extra Dense layers
    mlp_hidden: tuple[int, ...] = (110, 80, 40)  # mlp: hidden widths
    activation: str = "tanh"  # of the Dense hidden layers (deep variants and MLP): relu | tanh
    scale_inputs: bool = True  # False: feed the raw observation (for comparison only)
    range_cap: float = 50.0  # ranges are capped here first
    range_transform: str = "log"  # linear: min(r, cap) / cap; log: log1p(min(r, cap)) / log1p(cap)
    distance_cap: float = 100.0  # distance is capped here first
    distance_transform: str = "linear"  # linear: min(d, cap) / cap; log: log1p(min(d, cap)) / log1p(cap)
    # index: k / 7; angle: k * 45 deg wrapped to (-180, 180] / 180; none: always 0 (ablation)
    prev_encoding: str = "angle"
    extra_inputs: tuple[str, ...] = ()  # names of EXTRA_INPUTS appended to the 11 inputs (default: none)
    distance_scale: float = 20.0  # the c of the distance-bounded input d / (d + c)
    memory: MemoryConfig = MemoryConfig()  # memory-* kinds: the map memory's grid, crop and ray radius

    @property
    def model_key(self) -> str:
        """The model's name in a run: ``name`` or, when empty, ``kind`` (never a PRNG key)."""
        return self.name or self.kind

    key = model_key  # the old name

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        if self.kind not in MODEL_KINDS:
            raise InputError(f"kind {self.kind!r} is not one of {', '.join(MODEL_KINDS)}")
        if self.range_transform not in RANGE_TRANSFORMS:
            raise InputError(f"range_transform {self.range_transform!r} is not one of {', '.join(RANGE_TRANSFORMS)}")
        if self.distance_transform not in RANGE_TRANSFORMS:
            raise InputError(f"distance_transform {self.distance_transform!r} is not one of "
                             f"{', '.join(RANGE_TRANSFORMS)}")
        if self.prev_encoding not in PREV_ENCODINGS:
            raise InputError(f"prev_encoding {self.prev_encoding!r} is not one of {', '.join(PREV_ENCODINGS)}")
        for name in self.extra_inputs:
            if name not in EXTRA_INPUTS:
                raise InputError(f"extra_inputs: {name!r} is not one of {', '.join(EXTRA_INPUTS)}")
        if len(set(self.extra_inputs)) != len(self.extra_inputs):
            raise InputError(f"extra_inputs names an input twice: {list(self.extra_inputs)}")
        if self.extra_inputs and not self.scale_inputs:
            raise InputError("extra_inputs need scale_inputs: true")
        if not (self.distance_scale > 0 and math.isfinite(self.distance_scale)):
            raise InputError(f"distance_scale must be positive and finite, got {self.distance_scale}")
        if self.kind in MEMORY_KINDS:
            self.memory.validate()
        if self.activation not in ACTIVATIONS:
            raise InputError(f"activation {self.activation!r} is not one of {', '.join(ACTIVATIONS)}")
        if self.hidden < 1:
            raise InputError(f"hidden must be >= 1, got {self.hidden}")
        if self.stack_layers < 2 and self.kind in ("lstm-stack", "gru-stack"):
            raise InputError(f"stack_layers must be >= 2 for lstm-stack, got {self.stack_layers}")
        for label, widths in (("deep_dense", self.deep_dense), ("mlp_hidden", self.mlp_hidden)):
            if any(int(w) < 1 for w in widths):
                raise InputError(f"{label} widths must be >= 1, got {list(widths)}")
        if self.kind in ("lstm-deep-in", "lstm-deep-out") and not self.deep_dense:
            raise InputError(f"deep_dense must name at least one layer for {self.kind}")
        if not (self.range_cap > 0 and math.isfinite(self.range_cap)):
            raise InputError(f"range_cap must be positive and finite, got {self.range_cap}")
        if not (self.distance_cap > 0 and math.isfinite(self.distance_cap)):
            raise InputError(f"distance_cap must be positive and finite, got {self.distance_cap}")


# ---------------------------------------------------------------------------- the layer description


class Layer(NamedTuple):
    """One layer of a model: ``kind`` "dense" or "lstm", the ``name`` of its parameters, its output ``width``
    and whether the activation follows it (``activate``: the hidden Dense layers)."""

    kind: str
    name: str
    width: int
    activate: bool = False


_HEAD = Layer("dense", "head", NUM_MOVES)


def _dense(prefix: str, widths) -> tuple[Layer, ...]:
    return tuple(Layer("dense", f"{prefix}_{i}", int(w), True) for i, w in enumerate(widths))


def _lstms(cfg: ModelConfig, count: int = 1) -> tuple[Layer, ...]:
    return tuple(Layer("lstm", f"lstm_{i}", cfg.hidden) for i in range(count))


def _grus(cfg: ModelConfig, count: int = 1) -> tuple[Layer, ...]:
    return tuple(Layer("gru", f"gru_{i}", cfg.hidden) for i in range(count))


# The model kinds: name -> the layers of a config of that kind (the one description every forward pass reads).
MODEL_PLANS: dict[str, Callable[[ModelConfig], tuple[Layer, ...]]] = {
    "lstm": lambda cfg: _lstms(cfg) + (_HEAD,),
    "lstm-deep-in": lambda cfg: _dense("in", cfg.deep_dense) + _lstms(cfg) + (_HEAD,),
    "lstm-deep-out": lambda cfg: _lstms(cfg) + _dense("out", cfg.deep_dense) + (_HEAD,),
    "lstm-stack": lambda cfg: _lstms(cfg, int(cfg.stack_layers)) + (_HEAD,),
    "mlp": lambda cfg: _dense("dense", cfg.mlp_hidden) + (_HEAD,),
    "gru": lambda cfg: _grus(cfg) + (_HEAD,),  # a GRUCell of ``hidden`` cells (carry: h alone)
    "gru-stack": lambda cfg: _grus(cfg, int(cfg.stack_layers)) + (_HEAD,),
    # the same networks fed the map memory's crop as well (jaxnav.agents.memory)
    "memory-lstm": lambda cfg: _lstms(cfg) + (_HEAD,),
    "memory-gru": lambda cfg: _grus(cfg) + (_HEAD,),
    "memory-mlp": lambda cfg: _dense("dense", cfg.mlp_hidden) + (_HEAD,),
}
MEMORY_KINDS = ("memory-lstm", "memory-gru", "memory-mlp")  # the kinds whose carry holds a map memory
RECURRENT = ("lstm", "gru")  # the layer kinds with a carry
MODEL_KINDS = tuple(MODEL_PLANS)


def layer_plan(cfg: ModelConfig) -> tuple[Layer, ...]:
    """The layers of ``cfg``, input to output (the last is the Dense(8) head)."""
    return MODEL_PLANS[cfg.kind](cfg)


def _num_layers(cfg: ModelConfig) -> int:
    return sum(layer.kind in RECURRENT for layer in layer_plan(cfg))


# ---------------------------------------------------------------------------- input scaling


def _scale_obs(cfg: ModelConfig, obs, xp):
    f32 = xp.float32
    ranges = xp.minimum(obs[..., RANGE_SLICE], f32(cfg.range_cap))
    if cfg.range_transform == "log":
        ranges = xp.log1p(ranges) / f32(math.log1p(cfg.range_cap))
    else:
        ranges = ranges / f32(cfg.range_cap)
    angle = obs[..., ANGLE : ANGLE + 1] / f32(math.pi)
    distance = xp.minimum(obs[..., DISTANCE : DISTANCE + 1], f32(cfg.distance_cap))
    if cfg.distance_transform == "log":
        distance = xp.log1p(distance) / f32(math.log1p(cfg.distance_cap))
    else:
        distance = distance / f32(cfg.distance_cap)
    prev = obs[..., PREV_ACTION : PREV_ACTION + 1]
    if cfg.prev_encoding == "angle":  # move k at k * 45 deg, in the frame of the goal angle: (-1, 1]
        prev = xp.where(prev > NUM_MOVES / 2, prev - NUM_MOVES, prev) / f32(NUM_MOVES / 2)
    elif cfg.prev_encoding == "none":  # the input is kept (same parameter count) but carries nothing
        prev = prev * f32(0)
    else:
        prev = prev / f32(NUM_MOVES - 1)
    parts = [ranges, angle, distance, prev]
    raw_angle = obs[..., ANGLE : ANGLE + 1]
    raw_prev = obs[..., PREV_ACTION : PREV_ACTION + 1]
    for name in cfg.extra_inputs:
        if name == "goal-sincos":
            parts.append(xp.concatenate([xp.sin(raw_angle), xp.cos(raw_angle)], axis=-1))
        elif name == "goal-rel-prev":  # move k points at angle k * 45 deg in the (row, col) = (y, x) frame
            rel = raw_angle - raw_prev * f32(math.pi / 4)
            parts.append(xp.concatenate([xp.sin(rel), xp.cos(rel)], axis=-1))
        elif name == "distance-bounded":
            d = obs[..., DISTANCE : DISTANCE + 1]
            parts.append(d / (d + f32(cfg.distance_scale)))
        else:  # prev-onehot
            k = xp.arange(NUM_MOVES, dtype=f32)
            parts.append((raw_prev == k).astype(f32))
    return xp.concatenate(parts, axis=-1)


def has_memory(cfg: ModelConfig) -> bool:
    """Whether ``cfg``'s carry holds a map memory (a ``memory-*`` kind)."""
    return cfg.kind in MEMORY_KINDS


def scaled_size(cfg: ModelConfig) -> int:
    """The width of :func:`scale_obs`'s output: 11 plus the extra inputs."""
    return OBS_SIZE + sum(EXTRA_INPUTS[name] for name in cfg.extra_inputs)


def input_size(cfg: ModelConfig) -> int:
    """The width of the network's input: :func:`scaled_size`, plus the memory crop (memory kinds)."""
    return scaled_size(cfg) + (cfg.memory.feature_size() if has_memory(cfg) else 0)


def scale_obs(cfg: ModelConfig, obs):
    """f32[..., 11] -> f32[..., scaled_size(cfg)]: the fixed, parameter-free input scaling of ``cfg`` (JAX)."""
    if not cfg.scale_inputs:
        return obs
    return _scale_obs(cfg, jnp.asarray(obs, jnp.float32), jnp)


def scale_obs_np(cfg: ModelConfig, obs: np.ndarray) -> np.ndarray:
    """The NumPy twin of :func:`scale_obs`."""
    obs = np.asarray(obs, np.float32)
    if not cfg.scale_inputs:
        return obs
    return _scale_obs(cfg, obs, np).astype(np.float32)


# ---------------------------------------------------------------------------- Flax modules


def _act(name: str):
    return {"relu": nn.relu, "tanh": nn.tanh}[name]


class PlanNet(nn.Module):
    """The Flax module of a :func:`layer_plan`: ``(carry, x) -> (carry, logits)``, carry ``()`` without LSTMs."""

    plan: tuple[Layer, ...]
    activation: str = "tanh"

    @nn.compact
    def __call__(self, carry, x):
        act = _act(self.activation)
        new_carry = []
        for layer in self.plan:
            if layer.kind == "lstm":
                layer_carry, x = nn.LSTMCell(layer.width, name=layer.name)(carry[len(new_carry)], x)
                new_carry.append(layer_carry)
            elif layer.kind == "gru":
                layer_carry, x = nn.GRUCell(layer.width, name=layer.name)(carry[len(new_carry)], x)
                new_carry.append(layer_carry)
            else:
                x = nn.Dense(layer.width, name=layer.name)(x)
                x = act(x) if layer.activate else x
        return tuple(new_carry), x


def build_module(cfg: ModelConfig) -> nn.Module:
    """The Flax module of ``cfg``."""
    cfg.validate()
    return PlanNet(plan=layer_plan(cfg), activation=cfg.activation)


def net_carry_for(cfg: ModelConfig):
    """The network's part of the carry at a path start: ``()`` for the MLP, else per recurrent layer ``(c, h)``
    (LSTM) or ``h`` (GRU), f32[hidden] each."""
    zeros = jnp.zeros((cfg.hidden,), jnp.float32)
    return tuple((zeros, zeros) if layer.kind == "lstm" else zeros
                 for layer in layer_plan(cfg) if layer.kind in RECURRENT)


def init_carry_for(cfg: ModelConfig):
    """One agent's carry at a path start: :func:`net_carry_for`, and for the memory kinds
    ``(memory_lib.empty_memory, net carry)``."""
    if has_memory(cfg):
        return (memory_lib.empty_memory(cfg.memory), net_carry_for(cfg))
    return net_carry_for(cfg)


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
        return _step_with_memory(cfg, carry, obs, lambda net, x: module.apply({"params": params}, net, x))

    return Policy(name=f"{cfg.model_key}-flax", init_carry=functools.partial(init_carry_for, cfg), apply=apply)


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


# ---------------------------------------------------------------------------- whole sequences (training)

_GATES_IN = ("ii", "if", "ig", "io")
_GATES_H = ("hi", "hf", "hg", "ho")


def _packed_lstm(p):
    """A Flax ``LSTMCell``'s four gates packed: ``(w_in f32[I, 4H], w_h f32[H, 4H], bias f32[4H])``."""
    w_in = jnp.concatenate([p[k]["kernel"] for k in _GATES_IN], axis=1)
    w_h = jnp.concatenate([p[k]["kernel"] for k in _GATES_H], axis=1)
    bias = jnp.concatenate([p[k]["bias"] for k in _GATES_H])
    return w_in, w_h, bias


def _lstm_update(z, c, hidden: int):
    """``(c', h')`` from the packed gate pre-activations ``z`` f32[..., 4H] (gates i, f, g, o).

    The sigmoids are computed as ``(1 + tanh(v / 2)) / 2``, so all 4H gates take a single
    tanh (XLA's CPU logistic is several times slower than its tanh); equal to
    ``flax.linen.LSTMCell`` to float rounding (the tests check it).
    """
    i, f, g, o = _lstm_gates(z, hidden)
    c = f * c + i * g
    return c, o * jnp.tanh(c)


def _lstm_gates(z, hidden: int):
    """``(i, f, g, o)``: the four gates of the packed pre-activations ``z`` f32[..., 4H] (sigmoids via tanh)."""
    sig = (jnp.tanh(0.5 * z[..., : 2 * hidden]) + 1.0) * 0.5
    g = jnp.tanh(z[..., 2 * hidden : 3 * hidden])
    o = (jnp.tanh(0.5 * z[..., 3 * hidden :]) + 1.0) * 0.5
    return sig[..., :hidden], sig[..., hidden:], g, o


def _lstm_layer_sequence(p, x, reset, hidden: int):
    """One LSTMCell layer over a batch of sequences with the four gates fused.

    ``x``: f32[B, T, I]; ``reset``: bool[B, T]. Returns f32[B, T, hidden]. The same
    arithmetic as ``flax.linen.LSTMCell`` (same parameters), with the input projection of
    every step done as one matmul before the scan and one recurrent matmul per step.
    """
    w_in, w_h, bias = _packed_lstm(p)
    z_in = jnp.einsum("bti,ij->tbj", x, w_in) + bias  # f32[T, B, 4H]
    batch = x.shape[0]
    zeros = jnp.zeros((batch, hidden), x.dtype)

    def step(carry, inp):
        c, h = carry
        z, r = inp
        c = jnp.where(r[:, None], 0.0, c)
        h = jnp.where(r[:, None], 0.0, h)
        c, h = _lstm_update(z + h @ w_h, c, hidden)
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
        i, f, u, o = _lstm_gates(zz + h_in @ w_h, hidden)  # the arithmetic of _lstm_update, gates kept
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
    (after the reset) and outgoing hidden state. The arithmetic of :func:`_lstm_update`; the gradient is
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


# ---------------------------------------------------------------------------- NumPy forward pass


def step_logits(cfg: ModelConfig, params, carry, obs):
    """``(carry, logits f32[8])``: one step of one agent, the fast path behind :func:`make_policy`.

    The same arithmetic as the Flax module (same parameters, same :func:`layer_plan`) with each LSTM
    layer's gates packed into one input and one recurrent matmul (the rollout's hot loop). Memory kinds first
    update their map memory and append its crop to the inputs.
    """
    return _step_with_memory(cfg, carry, obs, functools.partial(_plan_step, cfg, params))


def _step_with_memory(cfg: ModelConfig, carry, obs, net_step):
    """``(carry, logits)``: ``net_step(net carry, x)`` on the scaled ``obs``; a memory kind first updates its map
    memory (``carry[0]``) and appends the crop to ``x``, and its network carry is ``carry[1]``."""
    x = scale_obs(cfg, obs)
    if not has_memory(cfg):
        return net_step(carry, x)
    mem, features = memory_lib.step_features(cfg.memory, carry[0], obs)
    net, logits = net_step(carry[1], jnp.concatenate([x, features], axis=-1))
    return (mem, net), logits


def _plan_step(cfg: ModelConfig, params, carry, x):
    """``(net carry, logits)``: the layers of :func:`layer_plan` on the network input ``x``, one step."""
    act = _act(cfg.activation)
    new_carry = []
    for layer in layer_plan(cfg):
        p = params[layer.name]
        if layer.kind == "lstm":
            c, h = carry[len(new_carry)]
            w_in, w_h, bias = _packed_lstm(p)
            c, h = _lstm_update(x @ w_in + h @ w_h + bias, c, layer.width)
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

    ``obs``: f32[B, T, 11] raw observations; ``reset``: bool[B, T], True where the carry goes
    back to the path-start carry before the step. Equal (to float rounding) to stepping
    :func:`make_policy`'s ``apply`` along each sequence, but several times faster on CPU: the
    memoryless layers run on all steps at once and each LSTM layer is one fused scan. Memory kinds compute
    their crop features first with one scan over the steps (no gradient), then run the network the same way.
    """
    act = _act(cfg.activation)
    x = scale_obs(cfg, obs)
    if has_memory(cfg):
        x = jnp.concatenate([x, memory_lib.sequence_features(cfg.memory, obs, reset)], axis=-1)
    for layer in layer_plan(cfg):
        p = params[layer.name]
        if layer.kind == "lstm":
            x = _lstm_layer_sequence(p, x, reset, layer.width)
        elif layer.kind == "gru":
            x = _gru_layer_sequence(p, x, reset, layer.width)
        else:
            x = _dense_seq(p, x)
            x = act(x) if layer.activate else x
    return x
