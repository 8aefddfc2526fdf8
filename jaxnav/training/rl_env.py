"""The auto-resetting training environment of recurrent PPO, over a packed :class:`~jaxnav.sim.bank.MapBank`.

Every agent runs the evaluation rules of :mod:`jaxnav.sim.env` (``apply_move``, ``judge``, the
``legal_moves`` of the protocol, ``observe_state``); when its episode ends (goal or budget)
it draws a new problem from a device-resident :class:`Pool` with ``jax.random`` and starts
again, its budget from :func:`jaxnav.sim.env.step_budget` under the same :class:`~jaxnav.sim.env.Protocol`.
The policy only ever samples legal moves (:func:`masked_logits`), so there are no collisions.

Rewards (:func:`reward`): ``goal_reward`` on success, ``-step_cost`` per step, potential-based
shaping ``shaping * (gamma * phi(s') - phi(s))`` with ``phi = -(A* distance to the goal)``
(Ng, Harada & Russell 1999: the optimal policy is unchanged; ``phi = 0`` at the goal itself, and a
timeout is a truncation, so ``phi(s')`` is kept there: the discounted shaping of an episode sums to
``gamma^T phi(s_T) - phi(s_0)``),
and an optional ``-revisit_penalty`` when the new cell is one of the last ``revisit_window``
cells. The distance fields are privileged: used for the reward (and the optional
behaviour-cloning labels) only, never as an input.

Memory of the fields: a fixed set of ``G`` goals per map (``goals_per_map``), each with one
distance field of its map's cells packed flat like the bank (:class:`TrainData`), stored as
f32 (default) or f16: ``maps * G * H * W * bytes``; on 512x512 maps one field is 1 MiB in f32
(0.5 MiB in f16), so the default 5 training maps x 8 goals take 40 MiB. The pool's problems
are ``starts_per_goal`` random reachable start cells of each goal, kept in order of distance
so a curriculum draws "the shortest first" as a prefix of the pool.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxnav.errors import JaxnavError
from jaxnav.maps.mapio import GridMap
from jaxnav.moves import DCOL, DROW, STEP_COST
from jaxnav.sim.bank import MapBank, build_bank
from jaxnav.sim.env import EnvState, Protocol, apply_move, at_goal, judge, legal_moves, observe_state, step_budget
from jaxnav.sim.sensing import initial_prev_action

FIELD_DTYPES = ("float32", "float16")
_DELTA = np.stack([DROW, DCOL], axis=1).astype(np.int32)  # i32[8, 2]
_SQRT2 = math.sqrt(2.0)


class Pool(struct.PyTreeNode):
    """``P`` training problems, sorted by A* distance (ascending)."""

    map_index: jnp.ndarray  # i32[P]
    start: jnp.ndarray  # i32[P, 2] (row, col)
    goal: jnp.ndarray  # i32[P, 2] (row, col)
    astar_steps: jnp.ndarray  # i32[P]: moves of an optimal path (no corner cutting)
    distance: jnp.ndarray  # f32[P]: optimal octile length
    slot: jnp.ndarray  # i32[P]: the distance field of the problem's goal


class TrainData(struct.PyTreeNode):
    """What the training environment reads: the bank, the packed goal fields and the pool (all arrays)."""

    bank: MapBank
    field: jnp.ndarray  # f32|f16[F]: slot s holds its map's cells at field_offset[s] (inf: unreachable)
    field_offset: jnp.ndarray  # i32[S]
    pool: Pool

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


class Agent(struct.PyTreeNode):
    """One training agent: its episode's :class:`EnvState` and bookkeeping (vmap adds a leading axis)."""

    env: EnvState
    slot: jnp.ndarray  # i32[]: field slot of the goal
    recent: jnp.ndarray  # i32[K, 2]: the last K cells visited, the start included (revisit penalty), -1 = empty
    ret: jnp.ndarray  # f32[]: undiscounted return of the episode so far


class StepInfo(struct.PyTreeNode):
    """What one step reports (vmap adds a leading axis)."""

    reward: jnp.ndarray  # f32[]
    done: jnp.ndarray  # bool[]: the episode ended at this step (the agent has been reset)
    success: jnp.ndarray  # bool[]
    ret: jnp.ndarray  # f32[]: the finished episode's return (valid where done)
    steps: jnp.ndarray  # i32[]: the finished episode's steps (valid where done)
    budget: jnp.ndarray  # i32[]: the finished episode's step budget (valid where done)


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


def build_data(grids: Sequence[GridMap], goals_per_map: int = 8, starts_per_goal: int = 256,
               min_length: float = 1.0, max_length: float = 300.0, seed: int = 0,
               field_dtype: str = "float32") -> TrainData:
    """The training data of ``grids``: ``goals_per_map`` random free goals per map, each with its
    distance field and ``starts_per_goal`` random start cells at distance in [min_length, max_length]."""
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
    pool = Pool(map_index=jnp.asarray(table[:, 0], jnp.int32), start=jnp.asarray(table[:, 1:3], jnp.int32),
                goal=jnp.asarray(table[:, 3:5], jnp.int32), astar_steps=jnp.asarray(octile_steps(distance)),
                distance=jnp.asarray(distance, jnp.float32), slot=jnp.asarray(table[:, 6], jnp.int32))
    return TrainData(bank=bank, field=jnp.asarray(np.concatenate(fields)),
                     field_offset=jnp.asarray(np.array(offsets, np.int32)), pool=pool)


# ---------------------------------------------------------------------------- device: one agent


def draw_problem(pool: Pool, key, max_distance):
    """i32[]: a pool index drawn uniformly among problems of distance <= ``max_distance`` (at least the first)."""
    count = jnp.searchsorted(pool.distance, jnp.asarray(max_distance, jnp.float32), side="right")
    return jax.random.randint(key, (), 0, jnp.maximum(count, 1)).astype(jnp.int32)


def start_agent(data: TrainData, protocol: Protocol, settings: RewardSettings, index) -> Agent:
    """The :class:`Agent` at the start of pool problem ``index`` (i32[])."""
    p = data.pool
    pos, goal = p.start[index], p.goal[index]
    budget = step_budget(protocol, p.astar_steps[index])
    success = at_goal(pos, goal, protocol)
    false = jnp.zeros((), bool)
    env = EnvState(pos=pos, goal=goal, prev_action=initial_prev_action(pos, goal, xp=jnp),
                   steps=jnp.zeros((), jnp.int32), done=success, success=success, collision=false, timeout=false,
                   length=jnp.zeros((), jnp.float32), map_index=p.map_index[index], budget=budget)
    recent = jnp.full((settings.revisit_window, 2), -1, jnp.int32).at[0].set(pos)  # the start cell counts
    return Agent(env=env, slot=p.slot[index], recent=recent, ret=jnp.zeros((), jnp.float32))


def goal_distance(data: TrainData, agent: Agent, pos=None):
    """f32[]: the A* distance from ``pos`` (default the agent's cell) to its goal (privileged)."""
    pos = agent.env.pos if pos is None else pos
    width = data.bank.width[agent.env.map_index]
    return data.field[data.field_offset[agent.slot] + pos[0] * width + pos[1]].astype(jnp.float32)


def masked_logits(logits, legal):
    """f32[8]: ``logits`` with illegal moves at -1e9 (all kept when no move is legal: the agent stays)."""
    return jnp.where(legal | ~jnp.any(legal), logits, jnp.float32(-1e9))


def expert_moves(data: TrainData, agent: Agent, legal):
    """bool[8]: the legal moves on an optimal path (step cost + destination distance within 1e-3 of the best)."""
    dest = agent.env.pos[None, :] + jnp.asarray(_DELTA)  # i32[8, 2]
    height, width = data.bank.height[agent.env.map_index], data.bank.width[agent.env.map_index]
    inside = (dest[:, 0] >= 0) & (dest[:, 0] < height) & (dest[:, 1] >= 0) & (dest[:, 1] < width)
    row, col = jnp.clip(dest[:, 0], 0, height - 1), jnp.clip(dest[:, 1], 0, width - 1)
    cost = data.field[data.field_offset[agent.slot] + row * width + col].astype(jnp.float32)
    cost = jnp.where(legal & inside, cost + jnp.asarray(STEP_COST, jnp.float32), jnp.inf)
    best = jnp.min(cost)
    return (cost <= best + 1e-3) & jnp.isfinite(cost)


def reward(settings: RewardSettings, phi_old, phi_new, success, revisited):
    """f32[]: goal reward, step cost, shaping gamma * phi(s') - phi(s), revisit penalty."""
    shaped = jnp.float32(settings.gamma) * phi_new - phi_old
    return (jnp.float32(settings.goal_reward) * success.astype(jnp.float32) - jnp.float32(settings.step_cost)
            + jnp.float32(settings.shaping) * shaped
            - jnp.float32(settings.revisit_penalty) * revisited.astype(jnp.float32))


def step_agent(data: TrainData, protocol: Protocol, settings: RewardSettings, agent: Agent, action, legal,
               key, max_distance) -> tuple[Agent, StepInfo]:
    """One step of ONE agent taking ``action`` (i32[]), auto-resetting to a new problem when the episode ends."""
    moved = legal[action]
    env = judge(apply_move(agent.env, action, moved), jnp.zeros((), bool), protocol)
    phi_old = -goal_distance(data, agent)
    phi_new = -goal_distance(data, agent, env.pos)
    revisited = jnp.any(jnp.all(agent.recent == env.pos[None, :], axis=1))
    r = reward(settings, phi_old, phi_new, env.success, revisited)
    recent = jnp.concatenate([env.pos[None, :], agent.recent[:-1]], axis=0)
    stepped = Agent(env=env, slot=agent.slot, recent=recent, ret=agent.ret + r)
    fresh = start_agent(data, protocol, settings, draw_problem(data.pool, key, max_distance))
    info = StepInfo(reward=r, done=env.done, success=env.success, ret=stepped.ret, steps=env.steps,
                    budget=env.budget)
    new = jax.tree_util.tree_map(lambda a, b: jnp.where(env.done, a, b), fresh, stepped)
    return new, info


def observe_agent(data: TrainData, protocol: Protocol, agent: Agent):
    """``(obs f32[11], legal bool[8])`` of one agent."""
    obs = observe_state(data.bank, agent.env, protocol.range_cap)
    return obs, legal_moves(data.bank, agent.env, protocol, obs)


__all__ = ["FIELD_DTYPES", "Agent", "Pool", "RewardSettings", "StepInfo", "TrainData", "build_data", "draw_problem",
           "expert_moves", "goal_distance", "masked_logits", "observe_agent", "octile_steps", "reward",
           "start_agent", "step_agent"]
