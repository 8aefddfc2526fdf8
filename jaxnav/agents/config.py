"""What a model is: its static config, its kind's layers, and the fixed input scaling it applies first.

- :class:`ModelConfig`: the static settings of one model (hashable), validated by :meth:`ModelConfig.validate`;
- :data:`MODEL_PLANS`: the kinds, name -> the :class:`Layer` list of a config of that kind (:func:`layer_plan`),
  the one description the Flax module, the fast step and the sequence pass of :mod:`jaxnav.agents.networks`
  all read;
- :func:`scale_obs` / :func:`scale_obs_np`: the parameter-free scaling of the raw observation of
  :func:`jaxnav.sim.sensing.observe`: ranges capped at ``range_cap`` and divided by it, angle / pi, distance
  capped at ``distance_cap`` and divided by it, previous action / 7, then the ``extra_inputs``. The cap
  matters: ranges on the Dragon Age maps run far past anything in the training mazes, and a capped input
  keeps them inside the trained range.

The kinds (``ModelConfig.kind``):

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

NumPy and JAX only (no Flax): the training config, the reference rollout and the networks import it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxnav.agents.memory import MemoryConfig
from jaxnav.agents.planner import FEATURES as FIELD_FEATURES
from jaxnav.agents.window import WindowConfig
from jaxnav.errors import ConfigError, InputError
from jaxnav.moves import NUM_MOVES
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
    window: WindowConfig = WindowConfig()  # planner-* kinds: the knowledge window and its field's sweeps
    field_scale: float = 4.0  # planner-* kinds: the relative neighbour distances are capped here and divided by it
    field_prior: float = 0.0  # planner-* kinds: > 0 adds -gain * features to the logits, gain learned from this
    # True: the agent owns its safety: when it acts (make_policy), the moves its own eight ranges prove illegal
    # (range 0: a wall, the map's edge or a cut corner) get the masking rule's logit, so it never walks into a wall
    # it sees, under either rule set. The training loss is not touched (train.loss: masked masks the same moves);
    # under the strict rules no move changes (its mask is the simulator's); the paper's plain argmax then counts
    # only true timeouts. Off by default: the paper's LSTM is its reproduction.
    safe_moves: bool = False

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
        if self.kind in PLANNER_KINDS:
            try:
                self.window.validate()
            except ConfigError as err:  # re-raised as the models' error kind, so the caller prefixes models.i
                raise InputError(str(err)) from None
            if not (self.field_scale > 0 and math.isfinite(self.field_scale)):
                raise InputError(f"field_scale must be positive and finite, got {self.field_scale}")
            if not (self.field_prior >= 0 and math.isfinite(self.field_prior)):
                raise InputError(f"field_prior must be >= 0 and finite, got {self.field_prior}")
        if not isinstance(self.safe_moves, bool | np.bool_):  # "no" would be truthy silently
            raise InputError(f"safe_moves must be true or false, got {self.safe_moves!r}")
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
# planner kinds with field_prior > 0: logits + gain * (-features), one learned scalar (jaxnav.agents.planner)
_PRIOR = Layer("prior", "prior", NUM_MOVES)


def _dense(prefix: str, widths) -> tuple[Layer, ...]:
    return tuple(Layer("dense", f"{prefix}_{i}", int(w), True) for i, w in enumerate(widths))


def _lstms(cfg: ModelConfig, count: int = 1) -> tuple[Layer, ...]:
    return tuple(Layer("lstm", f"lstm_{i}", cfg.hidden) for i in range(count))


def _prior(cfg: ModelConfig) -> tuple[Layer, ...]:
    return (_PRIOR,) if cfg.field_prior > 0 else ()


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
    # the same networks fed the field's relative neighbour distances (jaxnav.agents.planner)
    "planner-lstm": lambda cfg: _lstms(cfg) + (_HEAD,) + _prior(cfg),
    "planner-gru": lambda cfg: _grus(cfg) + (_HEAD,) + _prior(cfg),
    "planner-mlp": lambda cfg: _dense("dense", cfg.mlp_hidden) + (_HEAD,) + _prior(cfg),
}
MEMORY_KINDS = ("memory-lstm", "memory-gru", "memory-mlp")  # the kinds whose carry holds a map memory
PLANNER_KINDS = ("planner-lstm", "planner-gru", "planner-mlp")  # the kinds whose carry holds a knowledge window
RECURRENT = ("lstm", "gru")  # the layer kinds with a carry
MODEL_KINDS = tuple(MODEL_PLANS)


def layer_plan(cfg: ModelConfig) -> tuple[Layer, ...]:
    """The layers of ``cfg``, input to output (the last is the Dense(8) head)."""
    return MODEL_PLANS[cfg.kind](cfg)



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
    """Whether ``cfg``'s carry holds a state beside the network's: a map memory (``memory-*``) or a knowledge window
    (``planner-*``); the carry is then ``(that state, network carry)``."""
    return cfg.kind in MEMORY_KINDS or cfg.kind in PLANNER_KINDS


def is_planner(cfg: ModelConfig) -> bool:
    """Whether ``cfg``'s carry holds a knowledge window and its field (a ``planner-*`` kind)."""
    return cfg.kind in PLANNER_KINDS


def feature_size(cfg: ModelConfig) -> int:
    """The width of the carried state's features appended to the scaled inputs (0 without one)."""
    if cfg.kind in PLANNER_KINDS:
        return FIELD_FEATURES
    return cfg.memory.feature_size() if cfg.kind in MEMORY_KINDS else 0


def scaled_size(cfg: ModelConfig) -> int:
    """The width of :func:`scale_obs`'s output: 11 plus the extra inputs."""
    return OBS_SIZE + sum(EXTRA_INPUTS[name] for name in cfg.extra_inputs)


def input_size(cfg: ModelConfig) -> int:
    """The width of the network's input: :func:`scaled_size`, plus the memory crop (memory kinds) or the field's
    features (planner kinds)."""
    return scaled_size(cfg) + feature_size(cfg)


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

