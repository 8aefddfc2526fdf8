"""The rules of a step, as a functional environment: a static :class:`Protocol`, a traced :class:`EnvState`, and
``reset`` / ``observe_state`` / ``step`` as pure functions for ONE agent (vmap them).

Static versus traced: everything in :class:`Protocol` is a Python value fixed at trace time
(changing it recompiles); everything in :class:`EnvState` and in the
:class:`~jaxnav.sim.bank.MapBank` is an array (changing it never recompiles).

Rules of one step (the same in :func:`jaxnav.testing.rollout.rollout_reference`):

1. the legal moves: without corner cutting, ``range > 0`` (the A* rule); with it, "the
   destination is inside the map and free";
2. the move (:func:`choose_action`, for a policy's logits): ``masked`` takes the most probable *legal* move
   (first index on ties; THE masking rule :func:`mask_logits`); ``argmax`` takes the most probable move, legal
   or not; :func:`step` and :func:`transition` take the integer move itself;
3. an illegal move leaves the agent in place; under ``argmax`` it is a *collision*: the episode
   ends as a failure (under ``masked`` it only costs the step);
4. otherwise the agent moves, ``length`` grows by 1 or sqrt(2), ``prev_action`` becomes the
   move and ``steps`` grows by one (a collision counts as a step too);
5. *success* when the euclidean distance to the goal is at most ``goal_radius`` (0: the
   goal cell itself); else *timeout* once ``steps`` reaches the budget;
6. a finished agent (``done``) is frozen: ``step`` returns its state unchanged.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxnav.errors import ConfigError
from jaxnav.moves import DCOL, DROW, NUM_MOVES, STEP_COST
from jaxnav.sim.bank import MapBank, ScenarioBatch, free_moves_at, ranges_at
from jaxnav.sim.sensing import RANGE_SLICE, initial_prev_action, observe

MOVE_RULES = ("masked", "argmax")
DEFAULT_BUDGET_FACTOR = 2.0

_DELTA = np.stack([DROW, DCOL], axis=1).astype(np.int32)  # i32[8, 2]
_STEP_COST32 = STEP_COST.astype(np.float32)  # f32[8]


@dataclasses.dataclass(frozen=True)
class Protocol:
    """Static rules of an evaluation (hashable; a jit static argument).

    Budget: ``budget_factor`` times the A* path's steps (rounded up) or an absolute
    ``budget_steps``; give at most one (neither means ``budget_factor=2.0``).

    Every field is checked: ``cut_corners`` a bool (not a truthy string), the numbers finite and in range
    (``goal_radius >= 0``, ``budget_factor > 0``, ``budget_steps`` a positive integer, ``range_cap > 0``),
    ``move_rule`` one of :data:`MOVE_RULES`; anything else is a one-line :class:`~jaxnav.errors.ConfigError`
    naming the field and the value.
    """

    name: str = "strict"
    cut_corners: bool = False  # True: a diagonal move needs only its destination free
    goal_radius: float = 0.0  # euclidean, in cells; 0 = the goal cell itself
    budget_factor: float | None = None
    budget_steps: int | None = None
    move_rule: str = "masked"  # "masked" | "argmax"
    range_cap: float | None = None  # optional cap of the observed ranges

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"protocol: name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.cut_corners, bool | np.bool_):  # "no" or 0 would be truthy or falsy silently
            raise ConfigError(f"protocol {self.name!r}: cut_corners must be True or False, got {self.cut_corners!r}")
        object.__setattr__(self, "cut_corners", bool(self.cut_corners))
        for field in ("goal_radius", "budget_factor", "budget_steps", "range_cap"):
            value = getattr(self, field)
            if value is not None and (isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real)
                                      or not math.isfinite(value)):
                raise ConfigError(f"protocol {self.name!r}: {field} must be a finite number, got {value!r}")
        if self.goal_radius is None:
            raise ConfigError(f"protocol {self.name!r}: goal_radius must be a finite number >= 0, got None")
        if self.budget_factor is not None and self.budget_steps is not None:
            raise ConfigError(f"protocol {self.name!r}: give budget_factor or budget_steps, not both")
        if self.budget_factor is None and self.budget_steps is None:
            object.__setattr__(self, "budget_factor", DEFAULT_BUDGET_FACTOR)
        if self.budget_factor is not None and not self.budget_factor > 0:
            raise ConfigError(f"protocol {self.name!r}: budget_factor must be positive, got {self.budget_factor!r}")
        if self.budget_steps is not None:
            if int(self.budget_steps) != self.budget_steps or self.budget_steps < 1:
                raise ConfigError(f"protocol {self.name!r}: budget_steps must be a positive integer, "
                                  f"got {self.budget_steps!r}")
            object.__setattr__(self, "budget_steps", int(self.budget_steps))
        if not isinstance(self.move_rule, str) or self.move_rule not in MOVE_RULES:
            raise ConfigError(f"protocol {self.name!r}: move_rule {self.move_rule!r} is not one of "
                              f"{', '.join(MOVE_RULES)}")
        if not self.goal_radius >= 0:
            raise ConfigError(f"protocol {self.name!r}: goal_radius must be >= 0, got {self.goal_radius!r}")
        if self.range_cap is not None and not self.range_cap > 0:
            raise ConfigError(f"protocol {self.name!r}: range_cap must be positive, got {self.range_cap!r}")

    @classmethod
    def strict(cls, **overrides) -> Protocol:
        """The default: no corner cutting, the goal cell itself, 2x the A* steps, masked moves."""
        return cls(**{"name": "strict", **overrides})

    @classmethod
    def paper(cls, move_rule: str = "argmax", **overrides) -> Protocol:
        """The authors' rules: corner cutting, success within distance 1, 1000 steps, plain argmax."""
        name = "paper" if move_rule == "argmax" else f"paper-{move_rule}"
        fields = {"name": name, "cut_corners": True, "goal_radius": 1.0, "budget_steps": 1000,
                  "move_rule": move_rule}
        return cls(**{**fields, **overrides})

    @property
    def goal_radius_sq(self) -> int:
        """The largest squared cell distance that counts as reaching the goal (exact integer test)."""
        return int(math.floor(self.goal_radius * self.goal_radius + 1e-9))


def step_budget(protocol: Protocol, astar_steps, xp=jnp):
    """i32[...]: each scenario's step budget from its A* step count (f32 arithmetic, shared with NumPy).

    Under a factor rule an unreachable problem (A* steps -1) gets budget 0: a timeout at reset.
    """
    astar_steps = xp.asarray(astar_steps, dtype=xp.int32)
    if protocol.budget_steps is not None:
        return xp.full(astar_steps.shape, int(protocol.budget_steps), dtype=xp.int32)
    scaled = xp.float32(protocol.budget_factor) * astar_steps.astype(xp.float32)
    return xp.maximum(xp.ceil(scaled), 0).astype(xp.int32)


class EnvState(struct.PyTreeNode):
    """One agent's state (vmap adds a leading axis to every field)."""

    pos: jnp.ndarray  # i32[2] (row, col)
    goal: jnp.ndarray  # i32[2] (row, col)
    prev_action: jnp.ndarray  # i32[]
    steps: jnp.ndarray  # i32[]: steps taken
    done: jnp.ndarray  # bool[]
    success: jnp.ndarray  # bool[]
    collision: jnp.ndarray  # bool[]
    timeout: jnp.ndarray  # bool[]
    length: jnp.ndarray  # f32[]: octile length travelled
    map_index: jnp.ndarray  # i32[]
    budget: jnp.ndarray  # i32[]: steps allowed


def at_goal(pos, goal, protocol: Protocol):
    """bool[]: whether ``pos`` is within ``goal_radius`` of ``goal`` (integer squared distance)."""
    delta = goal - pos
    return delta[0] * delta[0] + delta[1] * delta[1] <= protocol.goal_radius_sq


def reset(bank: MapBank, scenario: ScenarioBatch, protocol: Protocol) -> EnvState:
    """The state at the start of ONE scenario (a :class:`ScenarioBatch` row of scalars / i32[2])."""
    del bank  # the start state needs no map lookup; kept for a uniform signature
    pos = jnp.asarray(scenario.start, jnp.int32)
    goal = jnp.asarray(scenario.goal, jnp.int32)
    budget = step_budget(protocol, scenario.astar_steps)
    success = at_goal(pos, goal, protocol)
    timeout = ~success & (budget <= 0)
    false = jnp.zeros((), bool)
    return EnvState(
        pos=pos, goal=goal, prev_action=initial_prev_action(pos, goal, xp=jnp),
        steps=jnp.zeros((), jnp.int32), done=success | timeout, success=success, collision=false,
        timeout=timeout, length=jnp.zeros((), jnp.float32),
        map_index=jnp.asarray(scenario.map_index, jnp.int32), budget=budget,
    )


def observe_state(bank: MapBank, state: EnvState, range_cap: float | None = None):
    """f32[11]: the observation of ``state`` (:func:`jaxnav.sim.sensing.observe` on the bank's ranges)."""
    return observe(ranges_at(bank, state.map_index, state.pos), state.pos, state.goal, state.prev_action, range_cap)


def legal_moves(bank: MapBank, state: EnvState, protocol: Protocol, obs=None):
    """bool[8]: the moves legal from ``state.pos`` under ``protocol``.

    ``obs``: optionally the observation of ``state`` already computed; without corner
    cutting its (possibly capped, cap > 0) ranges say which moves are legal, which saves a
    second gather.
    """
    if protocol.cut_corners:
        return free_moves_at(bank, state.map_index, state.pos)
    ranges = ranges_at(bank, state.map_index, state.pos) if obs is None else obs[:NUM_MOVES]
    return ranges > 0


ILLEGAL_LOGIT = -1e9  # what THE masking rule puts in place of an illegal move's logit


def mask_logits(logits, legal):
    """f32[..., 8]: THE masking rule: ``logits`` with every illegal move at :data:`ILLEGAL_LOGIT` (-1e9, finite, so
    ``softmax`` gives it probability 0 and ``p * log p`` stays 0); an agent with no legal move at all keeps its
    logits (it will stay where it is). ``legal``: bool[..., 8]."""
    anything = jnp.any(legal, axis=-1, keepdims=True)
    return jnp.where(legal | ~anything, logits, jnp.float32(ILLEGAL_LOGIT))


def own_legal(obs):
    """bool[..., 8]: the moves an agent's own raw observation ``obs`` f32[..., 11+] proves legal: range > 0 (the ranges
    end where a move would enter a blocked cell, leave the map or cut a corner, so a positive range is a legal move
    under both rule sets, with or without corner cutting; a range is capped, if at all, at a positive value)."""
    return obs[..., RANGE_SLICE] > 0


def mask_own_moves(logits, obs):
    """f32[..., 8]: THE masking rule (:func:`mask_logits`) with the moves the agent's own ``obs`` proves legal
    (:func:`own_legal`): the masked loss of training and an agent's own safety (``ModelConfig.safe_moves``), computed
    from the agent's inputs, never from the simulator's mask. Under the strict rules it equals :func:`mask_logits`
    with :func:`legal_moves`."""
    return mask_logits(logits, own_legal(obs))


def choose_action(logits, legal, move_rule: str):
    """i32[]: the move taken: the most probable legal one (``masked``) or the most probable one (``argmax``)."""
    if move_rule == "masked":
        logits = mask_logits(logits, legal)
    return jnp.argmax(logits).astype(jnp.int32)


def apply_move(state: EnvState, action, moved) -> EnvState:
    """Move by ``action`` when ``moved`` (else stay), count the step and the length."""
    delta = jnp.asarray(_DELTA)[action]
    cost = jnp.asarray(_STEP_COST32)[action]
    return state.replace(
        pos=jnp.where(moved, state.pos + delta, state.pos),
        length=state.length + jnp.where(moved, cost, jnp.float32(0)),
        prev_action=action,
        steps=state.steps + 1,
    )


def judge(state: EnvState, collided, protocol: Protocol) -> EnvState:
    """Set success / collision / timeout / done after a move."""
    success = at_goal(state.pos, state.goal, protocol)
    collision = collided & ~success
    timeout = ~success & ~collision & (state.steps >= state.budget)
    return state.replace(success=success, collision=collision, timeout=timeout,
                         done=success | collision | timeout)


def freeze_done(old: EnvState, new: EnvState) -> EnvState:
    """``old`` where it was already done, else ``new``."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(old.done, a, b), old, new)


def transition(state: EnvState, action, legal, protocol: Protocol) -> EnvState:
    """THE rule of one step for an integer ``action`` (i32[]), given the ``legal`` moves (bool[8]) of ``state``.

    A legal move moves; an illegal one leaves the agent in place and costs a step, and under the ``argmax``
    move rule (the paper's) it is a collision that ends the episode. No freezing and no reset here: the
    rollout freezes finished agents (:func:`step`), the environment of :mod:`jaxnav.sim.gymnax_env` resets them.
    """
    moved = legal[action]
    collided = ~moved if protocol.move_rule == "argmax" else jnp.zeros((), bool)
    return judge(apply_move(state, action, moved), collided, protocol)


def step(bank: MapBank, state: EnvState, action, protocol: Protocol, legal=None) -> EnvState:
    """One step of ONE agent taking ``action`` (i32[]); a finished agent stays frozen (see the module docstring).

    ``legal``: optionally :func:`legal_moves` of ``state``, already computed (saves a gather).
    """
    legal = legal_moves(bank, state, protocol) if legal is None else legal
    return freeze_done(state, transition(state, action, legal, protocol))


__all__ = ["ILLEGAL_LOGIT", "MOVE_RULES", "NUM_MOVES", "EnvState", "Protocol", "apply_move", "at_goal",
           "choose_action", "freeze_done", "judge", "legal_moves", "mask_logits", "mask_own_moves", "observe_state",
           "own_legal", "reset", "step",
           "step_budget", "transition"]


def describe_protocol(protocol) -> str:
    """The simulator rules of a :class:`jaxnav.sim.rules.Protocol` in words."""
    move = ("masked: the most probable legal move" if protocol.move_rule == "masked"
            else "plain argmax: an illegal move is a collision")
    corners = "diagonals may cut corners" if protocol.cut_corners else "no corner cutting"
    goal = ("success = the goal cell itself" if protocol.goal_radius == 0
            else f"success = within euclidean distance {protocol.goal_radius:g} of the goal")
    budget = (f"step budget {protocol.budget_steps} steps (absolute)" if protocol.budget_steps is not None
              else f"step budget {protocol.budget_factor:g}x the optimal A* path's steps")
    cap = "" if protocol.range_cap is None else f"; observed ranges capped at {protocol.range_cap:g}"
    return f"protocol `{protocol.name}`: move rule {move}; {corners}; {goal}; {budget}{cap}"


def short_protocol(protocol) -> str:
    """The simulator rules in a few words: move rule, corners, goal radius, budget."""
    budget = (f"{protocol.budget_steps} steps" if protocol.budget_steps is not None
              else f"{protocol.budget_factor:g}x A* steps")
    corners = "corner cutting" if protocol.cut_corners else "no corner cutting"
    return f"{protocol.move_rule}, {corners}, goal radius {protocol.goal_radius:g}, budget {budget}"
