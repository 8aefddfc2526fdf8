"""The environment, gymnax-style: ``reset(key, params) -> (obs, state)`` and
``step(key, state, action, params) -> (obs, state, reward, terminated, truncated, info)`` for ONE agent
(``jax.jit(jax.vmap(env.step))`` over thousands), auto-resetting inside ``step`` as gymnax 1.1 does.

:class:`NavEnv` holds only static settings (the :class:`~jaxnav.sim.rules.Protocol`, the
:class:`RewardSettings`, whether the mask is in the observation): hashable, nothing traced. Everything that
differs between scenarios is in :class:`EnvParams` (a pytree): the packed :class:`~jaxnav.sim.bank.MapBank`,
the :class:`Pool` of problems that ``reset`` draws from, their goals' distance fields (privileged: for the
reward and the optional behaviour-cloning labels only, never an input) and the curriculum's
``max_distance``. :func:`make` builds both from maps on the host. The methods are plain functions of their
arguments: jit and vmap them at the edge.

Every agent runs the evaluation's rules: :func:`jaxnav.sim.rules.transition` (THE step rule: an illegal move
leaves the agent in place and costs a step under ``strict``, and is a collision that ends the episode under the
paper's ``argmax`` rule), the ``legal_moves`` of the protocol, ``observe_state``, budgets from
:func:`jaxnav.sim.rules.step_budget`. Reaching the goal (or colliding) *terminates*; the step budget (the protocol's
factor times the problem's A* steps, or its absolute steps) *truncates*. When an episode ends the agent draws a new
problem from the pool with the step's key (the transition itself is deterministic, so the whole key goes to the
reset) and starts again; ``info["final_observation"]`` is the last observation of the finished episode.

Rewards (:func:`reward`; the rewards recurrent PPO trains on): ``goal_reward`` on success, ``-step_cost`` per step,
potential-based shaping ``shaping * (gamma * phi(s') - phi(s))`` with ``phi = -(A* distance to the goal)``
(Ng, Harada & Russell 1999: the optimal policy is unchanged; ``phi = 0`` at the goal itself, and a
timeout is a truncation, so ``phi(s')`` is kept there: the discounted shaping of an episode sums to
``gamma^T phi(s_T) - phi(s_0)``), and an optional ``-revisit_penalty`` when the new cell is one of the last
``revisit_window`` cells.

The observation: f32[11] (:func:`jaxnav.sim.sensing.observe`: 8 ranges, angle and distance to the goal, previous
move); with ``mask_in_obs`` an :class:`Observation` ``(vector f32[11], action_mask bool[8])`` as Jumanji has it.
The legal-move mask is always ``info["action_mask"]`` (of the returned observation) and ``env.action_mask(state)``
(the same mask, e.g. after ``reset``); ``info["invalid_action"]`` flags a traced move outside 0..7. The state
carries its cell's observation, legal moves and shaping potential (:class:`NavState`), kept by every step and reset:
a step looks the new cell's ranges up once and gathers one distance-field value, and a reset gathers one packed
:class:`Pool` row.

Memory of the fields: a fixed set of ``G`` goals per map (``goals_per_map``), each with one
distance field of its map's cells packed flat like the bank (in :class:`EnvParams`), stored as
f32 (default) or f16: ``maps * G * H * W * bytes``; on 512x512 maps one field is 1 MiB in f32
(0.5 MiB in f16), so the default 5 training maps x 8 goals take 40 MiB. The pool's problems
are ``starts_per_goal`` random reachable start cells of each goal, kept in order of distance
so a curriculum draws "the shortest first" as a prefix of the pool.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxnav.errors import ConfigError, InputError, JaxnavError
from jaxnav.maps.mapio import GridMap
from jaxnav.moves import DCOL, DROW, NUM_MOVES, STEP_COST
from jaxnav.sim import spaces
from jaxnav.sim.bank import MapBank, build_bank
from jaxnav.sim.policy import key_data
from jaxnav.sim.rules import EnvState, Protocol, at_goal, legal_moves, observe_state, step_budget, transition
from jaxnav.sim.sensing import OBS_SIZE, initial_prev_action, observe

FIELD_DTYPES = ("float32", "float16")
_DELTA = np.stack([DROW, DCOL], axis=1).astype(np.int32)  # i32[8, 2]
_SQRT2 = math.sqrt(2.0)
_BITS = (1 << np.arange(NUM_MOVES)).astype(np.uint8)  # u8[8]: bit k = move k


class Pool(struct.PyTreeNode):
    """``P`` training problems, sorted by A* distance (ascending), each one packed row: a reset is one gather.

    Columns of ``rows`` (i32[P, 20]; the f32 columns stored bitwise): 0 map index, 1-2 start (row, col), 3-4 goal,
    5 A* steps, 6 field slot, 7 the bank's free-move bits at the start (corner-cutting legality), 8 the shaping
    potential at the start (f32: minus its goal field's value as stored), 9-19 the observation at the start
    (f32[11], uncapped ranges: a reset computes no atan2).
    """

    rows: jnp.ndarray  # i32[P, 20]: see above
    distance: jnp.ndarray  # f32[P]: optimal octile length (the curriculum's count of allowed problems)

    @property
    def map_index(self):
        """i32[P]"""
        return self.rows[..., 0]

    @property
    def start(self):
        """i32[P, 2] (row, col)"""
        return self.rows[..., 1:3]

    @property
    def goal(self):
        """i32[P, 2] (row, col)"""
        return self.rows[..., 3:5]

    @property
    def astar_steps(self):
        """i32[P]: moves of an optimal path (no corner cutting)"""
        return self.rows[..., 5]

    @property
    def slot(self):
        """i32[P]: the distance field of the problem's goal"""
        return self.rows[..., 6]

    @property
    def start_free(self):
        """i32[P]: the bank's free-move bits at the start (bit k: move k's destination is free)"""
        return self.rows[..., 7]

    @property
    def start_phi(self):
        """f32[P]: the shaping potential at the start"""
        return jax.lax.bitcast_convert_type(self.rows[..., 8], jnp.float32)

    @property
    def start_obs(self):
        """f32[P, 11]: the observation at the start (uncapped ranges)"""
        return jax.lax.bitcast_convert_type(self.rows[..., 9:20], jnp.float32)


def pack_pool_rows(table, free_bits, phi, obs) -> np.ndarray:
    """i32[P, 20]: :class:`Pool` rows from ``table`` (i32[P, 7]: map, start, goal, A* steps, slot), ``free_bits``
    (u8[P]), ``phi`` (f32[P]) and ``obs`` (f32[P, 11])."""
    phi = np.asarray(phi, np.float32).view(np.int32)[:, None]
    obs = np.ascontiguousarray(np.asarray(obs, np.float32)).view(np.int32)
    return np.concatenate([np.asarray(table, np.int32), np.asarray(free_bits, np.int32)[:, None], phi, obs], axis=1)


class EnvParams(struct.PyTreeNode):
    """What the environment reads (all arrays, traced): the bank, the packed goal fields, the pool, the curriculum."""

    bank: MapBank
    field: jnp.ndarray  # f32|f16[F]: slot s holds its map's cells at field_offset[s] (inf: unreachable)
    field_offset: jnp.ndarray  # i32[S]
    pool: Pool
    max_distance: jnp.ndarray  # f32[]: reset draws problems of optimal length <= this (at least the shortest)

    def field_nbytes(self) -> int:
        """Bytes held by the distance fields."""
        return int(np.asarray(self.field).nbytes)


@dataclasses.dataclass(frozen=True)
class RewardSettings:
    """Static reward settings (hashable).

    ``gamma`` of the shaping: Ng et al.'s ``gamma * phi(s') - phi(s)`` with the PPO discount is
    invariant for the discounted return, but on 300-step paths it pays ``(1 - gamma) * distance``
    per step for merely being far from the goal (+2 per step at distance 200 with gamma 0.99,
    more than a step towards the goal earns): measured, it made PPO worse. The default 1.0 gives
    ``phi(s') - phi(s)``, invariant for the undiscounted episodic return.
    """

    goal_reward: float = 1.0
    step_cost: float = 0.01
    shaping: float = 0.1  # weight of gamma * phi(s') - phi(s), phi = -distance
    gamma: float = 1.0  # the discount of the shaping term; see below
    revisit_penalty: float = 0.0
    revisit_window: int = 8

    def __post_init__(self):
        message = reward_error(self.options())
        if message is not None:
            raise ConfigError(f"rewards: {message}")

    def options(self) -> dict:
        """The settings under their option names (:data:`REWARD_OPTIONS`: ``gamma`` is ``shaping_gamma``)."""
        return {"goal_reward": self.goal_reward, "step_cost": self.step_cost, "shaping": self.shaping,
                "shaping_gamma": self.gamma, "revisit_penalty": self.revisit_penalty,
                "revisit_window": self.revisit_window}

    @classmethod
    def from_options(cls, options) -> RewardSettings:
        """The settings of a mapping with (at least) the :data:`REWARD_OPTIONS` keys; raises
        :class:`~jaxnav.errors.ConfigError` naming the first one out of range (:func:`reward_error`)."""
        return cls(goal_reward=options["goal_reward"], step_cost=options["step_cost"], shaping=options["shaping"],
                   gamma=options["shaping_gamma"], revisit_penalty=options["revisit_penalty"],
                   revisit_window=options["revisit_window"])


REWARD_OPTIONS = ("goal_reward", "step_cost", "shaping", "shaping_gamma", "revisit_penalty", "revisit_window")


def reward_error(options) -> str | None:
    """The one rule of the reward settings, for :func:`make`, PPO (``ppo.*``) and :class:`RewardSettings` alike:
    ``"NAME must be ..., got VALUE"`` for the first of :data:`REWARD_OPTIONS` in ``options`` out of range, None when
    all are good. Rewards and costs are finite numbers >= 0, ``shaping_gamma`` in (0, 1], ``revisit_window`` a
    positive integer."""
    for key in ("goal_reward", "step_cost", "shaping", "revisit_penalty"):
        value = options[key]
        if not _is_number(value) or not (math.isfinite(value) and value >= 0):
            return f"{key} must be a finite number >= 0, got {value!r}"
    gamma = options["shaping_gamma"]
    if not _is_number(gamma) or not 0 < gamma <= 1:
        return f"shaping_gamma must be a number in (0, 1], got {gamma!r}"
    window = options["revisit_window"]
    if not _is_number(window) or not math.isfinite(window) or int(window) != window or window < 1:
        return f"revisit_window must be a positive integer, got {window!r}"
    return None


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


REWARD_DEFAULTS = RewardSettings().options()  # option -> default: the one source of make's and PPO's defaults


class NavState(struct.PyTreeNode):
    """One agent's episode: its :class:`~jaxnav.sim.rules.EnvState` and bookkeeping (vmap adds a leading axis)."""

    env: EnvState
    slot: jnp.ndarray  # i32[]: field slot of the goal
    recent: jnp.ndarray  # i32[K, 2]: the last K cells visited, the start included (revisit penalty), -1 = empty
    ret: jnp.ndarray  # f32[]: undiscounted return of the episode so far
    phi: jnp.ndarray  # f32[]: the shaping potential of the agent's cell, -(A* distance to the goal): one gather a step
    legal: jnp.ndarray  # bool[8]: the legal moves from the agent's cell (the protocol's rule; info["action_mask"])
    obs: jnp.ndarray  # f32[11]: the agent's observation at its cell (the protocol's range cap applied)


class StepInfo(struct.PyTreeNode):
    """What one step reports (vmap adds a leading axis)."""

    reward: jnp.ndarray  # f32[]
    done: jnp.ndarray  # bool[]: the episode ended at this step (the agent has been reset)
    success: jnp.ndarray  # bool[]
    ret: jnp.ndarray  # f32[]: the finished episode's return (valid where done)
    steps: jnp.ndarray  # i32[]: the finished episode's steps (valid where done)
    budget: jnp.ndarray  # i32[]: the finished episode's step budget (valid where done)
    collision: jnp.ndarray  # bool[]: the finished episode ended in a collision (the paper's rule)
    length: jnp.ndarray  # f32[]: the finished episode's octile length (valid where done)


class Observation(NamedTuple):
    """The observation with its legal-move mask (``mask_in_obs=True``; Jumanji's layout)."""

    vector: jnp.ndarray  # f32[11]: :func:`jaxnav.sim.sensing.observe`
    action_mask: jnp.ndarray  # bool[8]: the legal moves


# ---------------------------------------------------------------------------- host: the data


def octile_steps(distance: np.ndarray) -> np.ndarray:
    """i32[N]: moves of an optimal path from its octile length ``a + b sqrt2`` (``a + b``; -1 if not finite).

    ``a`` and ``b`` are unique because sqrt2 is irrational; every optimal path has the same.
    """
    distance = np.asarray(distance, np.float64)
    out = np.full(distance.shape, -1, np.int32)
    for i, d in enumerate(distance):
        if not np.isfinite(d):
            continue
        b = np.arange(int(d / _SQRT2 + 1e-9) + 1)
        a = d - b * _SQRT2
        ok = np.abs(a - np.round(a)) < 1e-6
        if not ok.any():
            raise JaxnavError(f"distance {d!r} is not a + b sqrt2")
        j = int(np.flatnonzero(ok)[0])
        out[i] = int(round(a[j])) + j
    return out


def build_params(grids: Sequence[GridMap], goals_per_map: int = 8, starts_per_goal: int = 256,
                 min_length: float = 1.0, max_length: float = 300.0, seed: int = 0,
                 field_dtype: str = "float32") -> EnvParams:
    """The :class:`EnvParams` of ``grids`` (host, NumPy; seeded): ``goals_per_map`` random free goals per map, each
    with its distance field and ``starts_per_goal`` random start cells at distance in [min_length, max_length]."""
    from jaxnav.planning.optimal import distance_field

    if field_dtype not in FIELD_DTYPES:
        raise JaxnavError(f"field_dtype {field_dtype!r} is not one of {', '.join(FIELD_DTYPES)}")
    if goals_per_map < 1 or starts_per_goal < 1:
        raise JaxnavError("goals_per_map and starts_per_goal must be >= 1")
    bank = build_bank(list(grids))
    rng = np.random.default_rng(seed)
    fields, offsets, rows = [], [], []
    offset = 0
    for m, grid in enumerate(grids):
        free = np.flatnonzero(~grid.blocked.reshape(-1))
        if free.size < 2:
            raise JaxnavError(f"map {grid.name!r} has fewer than two free cells")
        for _ in range(goals_per_map):
            for _attempt in range(20):
                goal = int(rng.choice(free))
                field = distance_field(grid.blocked, divmod(goal, grid.width)).reshape(-1)
                ok = np.flatnonzero(np.isfinite(field) & (field >= min_length) & (field <= max_length))
                if ok.size:
                    break
            else:
                raise JaxnavError(f"map {grid.name!r}: no start at distance {min_length}-{max_length} of 20 goals")
            slot = len(offsets)
            starts = rng.choice(ok, size=starts_per_goal, replace=ok.size < starts_per_goal)
            for s in starts:
                rows.append((m, *divmod(int(s), grid.width), *divmod(goal, grid.width), float(field[s]), slot))
            fields.append(field.astype(field_dtype))
            offsets.append(offset)
            offset += field.size
    if offset >= 2**31:
        raise JaxnavError(f"{offset} field cells do not fit int32 indices")
    table = np.array(rows, dtype=np.float64)
    table = table[np.argsort(table[:, 5], kind="stable")]
    distance = table[:, 5]
    steps = octile_steps(distance)
    rows = np.concatenate([table[:, 0:5], steps[:, None], table[:, 6:7]], axis=1).astype(np.int32)
    cells = np.asarray(bank.offset)[rows[:, 0]] + rows[:, 1] * np.asarray(bank.width)[rows[:, 0]] + rows[:, 2]
    field = np.concatenate(fields)
    field_offset = np.array(offsets, np.int32)
    start_cells = field_offset[rows[:, 6]] + rows[:, 1] * np.asarray(bank.width)[rows[:, 0]] + rows[:, 2]
    obs = np.asarray(_start_observations(np.asarray(bank.ranges)[cells], rows[:, 1:3], rows[:, 3:5]))
    packed = pack_pool_rows(rows, np.asarray(bank.free_moves)[cells], -field[start_cells].astype(np.float32), obs)
    pool = Pool(rows=jnp.asarray(packed), distance=jnp.asarray(distance, jnp.float32))
    return EnvParams(bank=bank, field=jnp.asarray(field), field_offset=jnp.asarray(field_offset), pool=pool,
                     max_distance=jnp.float32(np.inf))


def _start_observations(ranges, start, goal):
    """f32[P, 11]: :func:`~jaxnav.sim.sensing.observe` at each start (uncapped), computed by the device's own
    arithmetic (one jitted vmap), so a reset's observation is bitwise the one a step computes."""
    start, goal = jnp.asarray(start, jnp.int32), jnp.asarray(goal, jnp.int32)

    def one(r, p, g):
        return observe(r, p, g, initial_prev_action(p, g, xp=jnp))

    return jax.jit(jax.vmap(one))(jnp.asarray(ranges, jnp.float32), start, goal)


# ---------------------------------------------------------------------------- device: one agent


def draw_problem(pool: Pool, key, max_distance):
    """i32[]: a pool index drawn uniformly among problems of distance <= ``max_distance`` (at least the first).

    One 32-bit draw (one threefry block) modulo the count: the modulo's bias is below ``count / 2**32`` (5e-5 for a
    pool of 200,000 problems). Auto-reset draws for every env at every step (vmap computes both sides of
    ``where(done, fresh, stepped)``); ``jax.random.randint`` (a split and two draws) made the whole step 1.5x
    slower (``benchmarks/env.py --ablations``). :func:`jaxnav.sim.threefry.bits32` (the same bits, unrolled) was
    not consistently faster here (one measurement 6 % slower, another 15 % faster: this machine's noise).
    """
    count = jnp.searchsorted(pool.distance, jnp.asarray(max_distance, jnp.float32), side="right")
    bits = jax.random.bits(key, (), jnp.uint32)
    return (bits % jnp.maximum(count, 1).astype(jnp.uint32)).astype(jnp.int32)


def start_episode(params: EnvParams, protocol: Protocol, settings: RewardSettings, index) -> NavState:
    """The :class:`NavState` at the start of pool problem ``index`` (i32[]; one gather of its row)."""
    row = params.pool.rows[index]
    pos, goal, map_index, astar_steps, slot = row[1:3], row[3:5], row[0], row[5], row[6]
    budget = step_budget(protocol, astar_steps)
    success = at_goal(pos, goal, protocol)
    false = jnp.zeros((), bool)
    env = EnvState(pos=pos, goal=goal, prev_action=initial_prev_action(pos, goal, xp=jnp),
                   steps=jnp.zeros((), jnp.int32), done=success, success=success, collision=false, timeout=false,
                   length=jnp.zeros((), jnp.float32), map_index=map_index, budget=budget)
    recent = jnp.full((settings.revisit_window, 2), -1, jnp.int32).at[0].set(pos)  # the start cell counts
    return NavState(env=env, slot=slot, recent=recent, ret=jnp.zeros((), jnp.float32),
                    phi=jax.lax.bitcast_convert_type(row[8], jnp.float32), legal=_row_legal(row, protocol),
                    obs=_row_observation(row, protocol))


def _row_observation(row, protocol: Protocol):
    """f32[11]: the observation at a pool row's start (its stored observation, the protocol's range cap applied)."""
    obs = jax.lax.bitcast_convert_type(row[9:20], jnp.float32)
    if protocol.range_cap is not None:
        obs = jnp.concatenate([jnp.minimum(obs[:NUM_MOVES], jnp.float32(protocol.range_cap)), obs[NUM_MOVES:]])
    return obs


def _row_legal(row, protocol: Protocol):
    """bool[8]: the legal moves at a pool row's start: its free-move bits (corner cutting) or its ranges > 0 (a cap
    is positive, so capped or not gives the same)."""
    if protocol.cut_corners:
        return (row[7] & jnp.asarray(_BITS, jnp.int32)) != 0
    return jax.lax.bitcast_convert_type(row[9:9 + NUM_MOVES], jnp.float32) > 0


def goal_distance(params: EnvParams, state: NavState, pos=None):
    """f32[]: the A* distance from ``pos`` (default the agent's cell) to its goal (privileged)."""
    pos = state.env.pos if pos is None else pos
    width = params.bank.width[state.env.map_index]
    return params.field[params.field_offset[state.slot] + pos[0] * width + pos[1]].astype(jnp.float32)


def expert_moves(params: EnvParams, state: NavState, legal):
    """bool[8]: the legal moves on an optimal path (step cost + destination distance within 1e-3 of the best)."""
    dest = state.env.pos[None, :] + jnp.asarray(_DELTA)  # i32[8, 2]
    height, width = params.bank.height[state.env.map_index], params.bank.width[state.env.map_index]
    inside = (dest[:, 0] >= 0) & (dest[:, 0] < height) & (dest[:, 1] >= 0) & (dest[:, 1] < width)
    row, col = jnp.clip(dest[:, 0], 0, height - 1), jnp.clip(dest[:, 1], 0, width - 1)
    cost = params.field[params.field_offset[state.slot] + row * width + col].astype(jnp.float32)
    cost = jnp.where(legal & inside, cost + jnp.asarray(STEP_COST, jnp.float32), jnp.inf)
    best = jnp.min(cost)
    return (cost <= best + 1e-3) & jnp.isfinite(cost)


def reward(settings: RewardSettings, phi_old, phi_new, success, revisited):
    """f32[]: goal reward, step cost, shaping gamma * phi(s') - phi(s), revisit penalty."""
    shaped = jnp.float32(settings.gamma) * phi_new - phi_old
    return (jnp.float32(settings.goal_reward) * success.astype(jnp.float32) - jnp.float32(settings.step_cost)
            + jnp.float32(settings.shaping) * shaped
            - jnp.float32(settings.revisit_penalty) * revisited.astype(jnp.float32))


def advance(params: EnvParams, protocol: Protocol, settings: RewardSettings, state: NavState, action,
            legal) -> tuple[NavState, StepInfo]:
    """One step of ONE agent taking ``action`` (i32[]) with the ``legal`` moves (bool[8]) of ``state``: the new state
    (before any reset) and what the step reports."""
    env = transition(state.env, action, legal, protocol)
    phi_old = state.phi  # = -goal_distance(params, state), carried (tested)
    phi_new = -goal_distance(params, state, env.pos)
    revisited = jnp.any(jnp.all(state.recent == env.pos[None, :], axis=1))
    r = reward(settings, phi_old, phi_new, env.success, revisited)
    recent = jnp.concatenate([env.pos[None, :], state.recent[:-1]], axis=0)
    obs = observe_state(params.bank, env, protocol.range_cap)  # one lookup of the new cell's ranges, for both
    stepped = NavState(env=env, slot=state.slot, recent=recent, ret=state.ret + r, phi=phi_new,
                       legal=legal_moves(params.bank, env, protocol, obs), obs=obs)
    info = StepInfo(reward=r, done=env.done, success=env.success, ret=stepped.ret, steps=env.steps,
                    budget=env.budget, collision=env.collision, length=env.length)
    return stepped, info


def auto_reset(params: EnvParams, protocol: Protocol, settings: RewardSettings, stepped: NavState, key,
               max_distance) -> NavState:
    """``stepped``, or where its episode has ended a new problem drawn with ``key`` (distance <= ``max_distance``)."""
    fresh = start_episode(params, protocol, settings, draw_problem(params.pool, key, max_distance))
    return restart_done(stepped, fresh)


def restart_done(stepped: NavState, fresh: NavState) -> NavState:
    """``fresh`` where ``stepped``'s episode has ended, else ``stepped``."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(stepped.env.done, a, b), fresh, stepped)


def step_episode(params: EnvParams, protocol: Protocol, settings: RewardSettings, state: NavState, action, legal,
                 key, max_distance) -> tuple[NavState, StepInfo]:
    """:func:`advance` then :func:`auto_reset`: one auto-resetting step of ONE agent."""
    stepped, info = advance(params, protocol, settings, state, action, legal)
    return auto_reset(params, protocol, settings, stepped, key, max_distance), info


def observe_episode(params: EnvParams, protocol: Protocol, state: NavState):
    """``(obs f32[11], legal bool[8])`` of one agent: what its state carries (every step and reset keeps them)."""
    del params, protocol
    return state.obs, state.legal


# ---------------------------------------------------------------------------- the gymnax-style environment


def _check_action(action):
    """i32[]: ``action`` if it is one integer move; a one-line :class:`~jaxnav.errors.InputError` otherwise
    (at trace time: a float, bool or wrong-shaped action, e.g. logits f32[8])."""
    dtype = jnp.result_type(action)
    if not jnp.issubdtype(dtype, jnp.integer):
        raise InputError(f"NavEnv.step: action must be an integer move 0..{NUM_MOVES - 1} (jaxnav.moves), got dtype "
                         f"{dtype}{list(jnp.shape(action))} (to act on logits, take jnp.argmax, or jaxnav.rollout)")
    if jnp.shape(action) != ():
        raise InputError(f"NavEnv.step: action must be one integer per environment (shape []), got shape "
                         f"{list(jnp.shape(action))} (jax.vmap(env.step) for a batch)")
    if isinstance(action, int | np.integer) and not 0 <= int(action) < NUM_MOVES:
        raise InputError(f"NavEnv.step: action {int(action)} is not a move 0..{NUM_MOVES - 1}")
    return jnp.asarray(action, jnp.int32)


@dataclasses.dataclass(frozen=True)
class NavEnv:
    """The environment's static settings; the gymnax 1.1 ``Environment`` interface (duck-typed).

    Hashable and free of arrays (its default :class:`EnvParams` is kept aside, out of ``==`` and ``hash``), so it
    can be a static argument and ``jit`` never sees ``self``.
    """

    protocol: Protocol = Protocol()
    rewards: RewardSettings = RewardSettings()
    mask_in_obs: bool = False  # the observation as Observation(vector, action_mask)
    params: EnvParams | None = dataclasses.field(default=None, compare=False, hash=False, repr=False)

    @property
    def default_params(self) -> EnvParams:
        """The :class:`EnvParams` :func:`make` built."""
        if self.params is None:
            raise InputError("this NavEnv has no default params: make it with jaxnav.make(...) or pass params")
        return self.params

    @property
    def name(self) -> str:
        return f"jaxnav-{self.protocol.name}"

    @property
    def num_actions(self) -> int:
        return NUM_MOVES

    def action_space(self, params: EnvParams | None = None) -> spaces.Discrete:
        """The eight moves of :mod:`jaxnav.moves`."""
        return spaces.Discrete(NUM_MOVES)

    def observation_space(self, params: EnvParams | None = None):
        """f32[11]: 8 ranges in [0, longest diagonal], angle in [-pi, pi], distance, previous move in [0, 7]."""
        params = self.default_params if params is None else params
        bank = params.bank
        reach = float(np.sqrt(2.0) * max(int(np.max(np.asarray(bank.height))), int(np.max(np.asarray(bank.width)))))
        low = np.array([0.0] * NUM_MOVES + [-math.pi, 0.0, 0.0], np.float32)
        high = np.array([reach] * NUM_MOVES + [math.pi, reach, NUM_MOVES - 1], np.float32)
        box = spaces.Box(low, high, (OBS_SIZE,), jnp.float32)
        if not self.mask_in_obs:
            return box
        return spaces.Dict({"vector": box, "action_mask": spaces.Box(0, 1, (NUM_MOVES,), jnp.bool_)})

    def _observation(self, obs, legal):
        return Observation(obs, legal) if self.mask_in_obs else obs

    def reset(self, key, params: EnvParams | None = None):
        """``(obs, state)``: a problem drawn from ``params.pool`` with ``key`` (distance <= ``params.max_distance``)."""
        params = self.default_params if params is None else params
        key = key_data(key, "NavEnv.reset")
        state = start_episode(params, self.protocol, self.rewards, draw_problem(params.pool, key, params.max_distance))
        obs, legal = observe_episode(params, self.protocol, state)
        return self._observation(obs, legal), state

    def action_mask(self, state: NavState, params: EnvParams | None = None):
        """bool[8]: the legal moves of ``state``'s agent (the protocol's rule), e.g. right after ``reset``; the same
        mask ``step`` reports as ``info["action_mask"]`` for the state it returns (``jax.vmap`` it for a batch)."""
        del params  # the state carries its legal moves
        return observe_episode(None, self.protocol, state)[1]

    def step(self, key, state: NavState, action, params: EnvParams | None = None):
        """``(obs, state, reward, terminated, truncated, info)`` after ``action`` (an integer move); a finished episode
        is replaced by a new one drawn with ``key`` (``obs`` is then its first observation; the finished episode's
        last one is ``info["final_observation"]``).

        A Python integer outside 0..7 is a one-line :class:`~jaxnav.errors.InputError`; a traced one (under
        ``jit``, ``vmap`` or ``scan``) cannot be checked on the host, so it is taken as an illegal move (the agent
        stays and the step counts; under the ``argmax`` move rule a collision) and ``info["invalid_action"]``
        (bool[]) is True for it (False for a move 0..7)."""
        params = self.default_params if params is None else params
        key = key_data(key, "NavEnv.step")
        action = _check_action(action)
        legal = state.legal
        inside = (action >= 0) & (action < NUM_MOVES)  # a traced move outside 0..7 is an illegal move (and flagged)
        action, legal = jnp.clip(action, 0, NUM_MOVES - 1), legal & inside
        stepped, report = advance(params, self.protocol, self.rewards, state, action, legal)
        new = auto_reset(params, self.protocol, self.rewards, stepped, key, params.max_distance)
        final, final_mask = observe_episode(params, self.protocol, stepped)
        obs, mask = observe_episode(params, self.protocol, new)  # a new episode's first observation where one ended
        terminated = report.success | report.collision
        truncated = report.done & ~terminated
        info = {"action_mask": mask, "success": report.success, "collision": report.collision,
                "steps": report.steps, "budget": report.budget, "length": report.length,
                "episode_return": report.ret, "terminated": terminated, "truncated": truncated,
                "final_observation": self._observation(final, final_mask), "invalid_action": ~inside}
        return self._observation(obs, mask), new, report.reward, terminated, truncated, info


# ---------------------------------------------------------------------------- make


MAKE_OPTIONS = {  # option -> (default, what it is); jaxnav.make's keyword arguments
    "goals_per_map": (8, "goals drawn per map, each with its distance field"),
    "starts_per_goal": (256, "start cells drawn per goal"),
    "min_length": (1.0, "shortest optimal length of a problem"),
    "max_length": (300.0, "longest optimal length of a problem"),
    "max_distance": (math.inf, "reset draws problems of optimal length <= this (a curriculum; params.max_distance)"),
    "seed": (0, "the seed of the goals and starts (host)"),
    "field_dtype": ("float32", "float32 | float16: the distance fields' storage"),
    "goal_reward": (REWARD_DEFAULTS["goal_reward"], "reward on reaching the goal"),
    "step_cost": (REWARD_DEFAULTS["step_cost"], "cost of every step"),
    "shaping": (REWARD_DEFAULTS["shaping"], "weight of the potential shaping phi(s') - phi(s), phi = -A* distance"),
    "shaping_gamma": (REWARD_DEFAULTS["shaping_gamma"], "the shaping's discount"),
    "revisit_penalty": (REWARD_DEFAULTS["revisit_penalty"], "cost of entering one of the last revisit_window cells"),
    "revisit_window": (REWARD_DEFAULTS["revisit_window"], "cells remembered for the revisit penalty"),
    "mask_in_obs": (False, "observations as Observation(vector, action_mask)"),
    "cache_dir": (None, "where the embedded default maps are generated (maps=None)"),
}


def grids_of(maps) -> list[GridMap]:
    """The :class:`GridMap` s of ``maps``: None (the embedded default training maps, generated once into the cache),
    a folder of ``.map`` files, a ``.map`` file, a :class:`GridMap`, a NumPy bool array (True = blocked), or a list
    of these. A one-line :class:`~jaxnav.errors.InputError` names what is wrong."""
    from jaxnav.maps.mapio import read_map

    if maps is None:
        raise InputError("grids_of(None): call make(maps=None) for the embedded default maps")
    items = list(maps) if isinstance(maps, list | tuple) else [maps]
    if not items:
        raise InputError("maps: an empty list (give a folder, .map files or NumPy bool arrays)")
    grids: list[GridMap] = []
    for i, item in enumerate(items):
        if isinstance(item, GridMap):
            grids.append(item)
        elif isinstance(item, str | Path):
            path = Path(item)
            if path.is_dir():
                files = sorted(path.glob("*.map"))
                if not files:
                    raise InputError(f"{path}: no .map files in this folder")
                grids.extend(read_map(f) for f in files)
            elif path.is_file():
                grids.append(read_map(path))
            else:
                raise InputError(f"{path}: no such map file or folder")
        else:
            grids.append(grid_from_array(item, f"map{i}"))
    return grids


def grid_from_array(blocked, name: str = "map") -> GridMap:
    """A :class:`GridMap` of ``blocked`` (NumPy bool[H, W], True = blocked); a one-line error for anything else."""
    arr = np.asarray(blocked) if isinstance(blocked, np.ndarray | list | jax.Array) else None
    if arr is None:
        raise InputError(f"{name}: expected a NumPy bool array (True = blocked), a .map path or a GridMap, "
                         f"got {type(blocked).__name__}")
    if arr.dtype != np.bool_:
        raise InputError(f"{name}: expected a bool array (True = blocked), got dtype {arr.dtype} "
                         f"(e.g. pass image == 0 to say which cells are blocked)")
    if arr.ndim != 2 or arr.size == 0:
        raise InputError(f"{name}: expected a non-empty 2-D grid, got shape {list(arr.shape)}")
    if arr.all():
        raise InputError(f"{name}: every cell is blocked")
    return GridMap(name, arr.copy())


def check_make_options(opt: dict) -> None:
    """A one-line :class:`~jaxnav.errors.InputError` naming the first of :func:`make`'s options (all of
    :data:`MAKE_OPTIONS`, defaults filled in) that is of the wrong type or out of range: counts are positive integers
    (``seed`` >= 0), rewards and costs finite and >= 0, ``shaping_gamma`` in (0, 1], lengths finite with
    ``0 <= min_length <= max_length``, ``max_distance`` >= ``min_length`` (inf: no curriculum; below the shortest
    problem every reset would draw that one problem), ``mask_in_obs`` a bool."""
    def bad(key, want):
        return InputError(f"make: {key} must be {want}, got {opt[key]!r}")

    for key in ("goals_per_map", "starts_per_goal", "seed"):
        value = opt[key]
        low = 0 if key == "seed" else 1
        if not _is_number(value) or not math.isfinite(value) or int(value) != value or value < low:
            raise bad(key, "an integer >= 0" if key == "seed" else "a positive integer")
    message = reward_error(opt)  # the rule PPO's settings follow too
    if message is not None:
        raise InputError(f"make: {message}")
    for key in ("min_length", "max_length"):
        if not _is_number(opt[key]) or not (math.isfinite(opt[key]) and opt[key] >= 0):
            raise bad(key, "a finite number >= 0")
    if opt["max_length"] < opt["min_length"]:
        raise bad("max_length", f"at least min_length ({opt['min_length']!r})")
    if not _is_number(opt["max_distance"]) or not opt["max_distance"] >= opt["min_length"]:
        raise bad("max_distance", f"a number >= min_length ({opt['min_length']!r}; inf: every problem)")
    if opt["field_dtype"] not in FIELD_DTYPES:
        raise bad("field_dtype", f"one of {', '.join(FIELD_DTYPES)}")
    if not isinstance(opt["mask_in_obs"], bool | np.bool_):
        raise bad("mask_in_obs", "True or False")
    if opt["cache_dir"] is not None and not isinstance(opt["cache_dir"], str | Path):
        raise bad("cache_dir", "a folder (str or Path) or None")


def make(maps=None, protocol="strict", **options) -> tuple[NavEnv, EnvParams]:
    """``(env, params)``: the environment on ``maps`` (see :func:`grids_of`; None = the embedded default training
    maps, nothing to download) under ``protocol`` ("strict", "paper" or a :class:`~jaxnav.sim.rules.Protocol`), and its
    :class:`EnvParams` (host-built, seeded). Options: :data:`MAKE_OPTIONS`, each checked (:func:`check_make_options`):
    a wrong type or a value out of range is a one-line :class:`~jaxnav.errors.InputError` naming it."""
    unknown = sorted(set(options) - set(MAKE_OPTIONS))
    if unknown:
        raise InputError(f"make: unknown option {unknown[0]!r} (options: {', '.join(MAKE_OPTIONS)})")
    opt = {k: options.get(k, default) for k, (default, _) in MAKE_OPTIONS.items()}
    proto = protocol_of(protocol)
    check_make_options(opt)
    if maps is None:
        from jaxnav.maps.generators import default_maps
        from jaxnav.maps.mapio import load_pair

        grids = [load_pair(p)[0] for p in default_maps(opt["cache_dir"], splits=("train",))["train"]]
    else:
        grids = grids_of(maps)
    params = build_params(grids, int(opt["goals_per_map"]), int(opt["starts_per_goal"]), float(opt["min_length"]),
                          float(opt["max_length"]), int(opt["seed"]), str(opt["field_dtype"]))
    params = params.replace(max_distance=jnp.float32(opt["max_distance"]))
    rewards = RewardSettings.from_options({k: float(opt[k]) for k in REWARD_OPTIONS if k != "revisit_window"}
                                          | {"revisit_window": int(opt["revisit_window"])})
    return NavEnv(protocol=proto, rewards=rewards, mask_in_obs=bool(opt["mask_in_obs"]), params=params), params


def protocol_of(protocol) -> Protocol:
    """``protocol`` as a :class:`~jaxnav.sim.rules.Protocol`: "strict", "paper" or a Protocol."""
    if isinstance(protocol, Protocol):
        return protocol
    presets = {"strict": Protocol.strict, "paper": Protocol.paper}
    if protocol not in presets:
        raise InputError(f"protocol {protocol!r} is not one of strict, paper (or a jaxnav.Protocol)")
    return presets[protocol]()
