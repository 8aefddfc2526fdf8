"""DAgger's device teacher: the free-space planner on the agent's knowledge window, inside the jitted rollout.

The host teachers (:mod:`jaxnav.planning.teacher`) label a whole walk after it ends, so a round can only mix
teacher and learner per problem. Here the teacher runs beside the learner in the same program, one
:class:`~jaxnav.agents.window.WindowState` and field per agent (:func:`jaxnav.agents.field.step`, the settings
``dagger.window``), so every step is labelled as it happens and the executor can be chosen per step:

- ``mixing: step``: at step ``t`` agent ``i`` executes the teacher's move when ``u < beta``, ``u`` uniform from
  ``fold_in(fold_in(key, i), t)``, else its own (the masked argmax of its logits);
- ``mixing: problem``: one coin per agent (``fold_in(key, i)``) for the whole walk (the host teachers' rule).

The label of every step is the teacher's move, masked to the legal moves (:func:`jaxnav.sim.rules.choose_action`
on :func:`jaxnav.agents.field.field_logits`). The observation recorded is the one both saw (its previous-move
input the executor's previous move, as :func:`jaxnav.training.dagger.label_walks` recomputes it). One program
per round: the steps come back to the host once, as :class:`jaxnav.training.dagger.Steps`.

The round's problems are split over the local devices (``python -m jaxnav.train`` makes one host device a core), the
longest first (most A* steps, dealt round-robin), each device streaming its share through its own slots. A walk is
keyed by its index in the round, so where and when it runs changes nothing: the labels are those of one device in
the problems' order, bit for bit (tested on three devices). ``benchmarks/planner.py --part dagger
--dagger-ablations`` times the three ways side by side.

The teacher is realizable: it sees exactly what the agent sees. Its own success with the same window is the
success of :func:`jaxnav.agents.field.field_policy` (``benchmarks/window.py --success``).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P

from jaxnav.agents import field as field_lib
from jaxnav.agents.window import WindowConfig, empty_window
from jaxnav.sim.bank import MapBank, ScenarioBatch
from jaxnav.sim.policy import Policy, key_data, restart_where
from jaxnav.sim.rollout import (
    AXIS,
    SLOTS,
    broadcast_rows,
    loop_length,
    make_mesh,
    next_rows,
    start_states,
    take_rows,
    where_rows,
)
from jaxnav.sim.rules import Protocol, choose_action, legal_moves, observe_state, step

MIXINGS = ("problem", "step")


class Labelled(NamedTuple):
    """One round's walks, step-major per agent (N agents, T loop steps)."""

    obs: np.ndarray  # f32[N, T, 11]: the observation at each step
    label: np.ndarray  # i32[N, T]: the teacher's (legal-masked) move there
    active: np.ndarray  # bool[N, T]: the agent was still walking at that step (False after it finished)
    by_teacher: np.ndarray  # bool[N, T]: the teacher's move was executed
    success: np.ndarray  # bool[N]: the walk reached its goal


def _agent_step(params, bank, beta, policy, window, protocol, mixing, shared, t, state, carry, teacher, agent_key,
                by_problem):
    """One agent's step at its own step ``t`` (both programs): the learner's logits, the teacher's label (its own
    window, or with ``shared`` the learner's window ``carry[0]``, the same settings, computed once), the executor's
    coin, the move. Returns ``(state', carry', teacher', (obs, label, use))``."""
    obs = observe_state(bank, state, protocol.range_cap)
    legal = legal_moves(bank, state, protocol, obs)
    step_key = jax.random.fold_in(agent_key, t)
    carry, logits = policy.apply(params, carry, obs, jax.random.fold_in(step_key, 1))
    teacher = () if shared else field_lib.step(window, teacher, obs)
    label = choose_action(field_lib.field_logits(carry[0] if shared else teacher), legal, "masked")
    own = choose_action(logits, legal, protocol.move_rule)
    use = (jax.random.uniform(step_key) < beta) if mixing == "step" else by_problem
    action = jnp.where(use, label, own)
    return step(bank, state, action, protocol, legal), carry, teacher, (obs, label, use)


def _program(params, bank, scenarios, rows, key, beta, *, policy, window, protocol, num_steps, mixing, shared,
             slots=None):
    """One scan over every scenario of a device at once (``rows`` i32[n]: their indices in the whole round, which key
    their walks); returns ``(obs, label, active, used, success)`` of :class:`Labelled`."""
    n = scenarios.map_index.shape[0]
    state = start_states(bank, scenarios, protocol, num_steps)
    agent_keys = _walk_keys(key, rows)
    carry = broadcast_rows(policy.init_carry(), n)
    teacher = () if shared else broadcast_rows(empty_window(window), n)
    whole_walk = jax.vmap(lambda k: jax.random.uniform(k) < beta)(agent_keys)
    agent_step = functools.partial(_agent_step, params, bank, beta, policy, window, protocol, mixing, shared)

    def agent(t, state, carry, teacher, agent_key, by_problem):
        active = ~state.done
        state, carry, teacher, (obs, label, use) = agent_step(t, state, carry, teacher, agent_key, by_problem)
        return state, carry, teacher, (obs, label, active, use & active)

    batch = jax.vmap(agent, in_axes=(None, 0, 0, 0, 0, 0))

    def body(loop, t):
        state, carry, teacher = loop
        state, carry, teacher, rec = batch(t, state, carry, teacher, agent_keys, whole_walk)
        return (state, carry, teacher), rec

    (state, _, _), (obs, label, active, used) = jax.lax.scan(body, (state, carry, teacher),
                                                             jnp.arange(num_steps, dtype=jnp.int32))
    swap = functools.partial(jnp.swapaxes, axis1=0, axis2=1)
    return swap(obs), swap(label), swap(active), swap(used), state.success


def _stream_program(params, bank, scenarios, rows, key, beta, *, policy, window, protocol, num_steps, mixing, shared,
                    slots):
    """:func:`_program` through ``slots`` agents (:func:`jaxnav.sim.rollout._stream_loop`'s scheme): a slot whose
    walk is done takes the next scenario, each walk keyed and stepped at its own step, every active step recorded at
    ``[row, step]`` (the scan's records on the active steps, bit for bit; zeros elsewhere)."""
    n = scenarios.map_index.shape[0]
    s = min(slots, n)
    start = start_states(bank, scenarios, protocol, num_steps)
    agent_keys = _walk_keys(key, rows)
    whole_walk = jax.vmap(lambda k: jax.random.uniform(k) < beta)(agent_keys)
    init = policy.init_carry()
    init_teacher = () if shared else empty_window(window)
    batch = jax.vmap(functools.partial(_agent_step, params, bank, beta, policy, window, protocol, mixing, shared))

    def cond(loop):
        return jnp.any(loop[3] >= 0)

    def body(loop):
        state, carry, teacher, row, nxt, success, rec = loop
        safe_row = jnp.maximum(row, 0)
        moving = ~state.done & (row >= 0)
        t = state.steps
        state, carry, teacher, (obs, label, use) = batch(t, state, carry, teacher, agent_keys[safe_row],
                                                         whole_walk[safe_row])
        at = (jnp.where(moving, row, n), t)
        rec = (rec[0].at[at].set(obs, mode="drop"), rec[1].at[at].set(label, mode="drop"),
               rec[2].at[at].set(True, mode="drop"), rec[3].at[at].set(use, mode="drop"))
        done = state.done & (row >= 0)
        success = success.at[jnp.where(done, row, n)].set(state.success, mode="drop")
        refill, taken, row, nxt = next_rows(done, row, nxt, n)
        state = where_rows(refill, take_rows(start, taken), state)
        carry = restart_where(refill, init, carry)
        teacher = teacher if shared else restart_where(refill, init_teacher, teacher)
        return state, carry, teacher, row, nxt, success, rec

    rec = (jnp.zeros((n, num_steps, 11), jnp.float32), jnp.zeros((n, num_steps), jnp.int32),
           jnp.zeros((n, num_steps), bool), jnp.zeros((n, num_steps), bool))
    first = jnp.arange(s, dtype=jnp.int32)
    loop = (take_rows(start, first), broadcast_rows(init, s), broadcast_rows(init_teacher, s), first, jnp.int32(s),
            start.success, rec)
    *_, success, (obs, label, active, used) = jax.lax.while_loop(cond, body, loop)
    return obs, label, active, used, success


def _walk_keys(key, rows):
    """The key of each walk: ``fold_in(key, row)``, ``row`` its index in the round (whatever device runs it)."""
    return jax.vmap(lambda i: jax.random.fold_in(key, i))(rows)


@functools.partial(jax.jit, static_argnames=("policy", "window", "protocol", "num_steps", "mixing", "shared",
                                             "slots", "mesh"))
def _sharded_program(params, bank, scenarios, rows, key, beta, *, policy, window, protocol, num_steps, mixing,
                     shared, slots, mesh):
    """:func:`_program` (``slots`` None) or :func:`_stream_program` on each device of ``mesh``, over its own slice of
    the scenarios (the records and outcomes come back in scenario order, split along the same axis)."""
    program = _program if slots is None else _stream_program
    body = functools.partial(program, policy=policy, window=window, protocol=protocol, num_steps=num_steps,
                             mixing=mixing, shared=shared, slots=slots)
    return jax.shard_map(body, mesh=mesh, in_specs=(P(), P(), P(AXIS), P(AXIS), P(), P()), out_specs=P(AXIS),
                         check_vma=False)(params, bank, scenarios, rows, key, beta)


def collect(policy: Policy, params, window: WindowConfig, bank: MapBank, scenarios: ScenarioBatch,
            protocol: Protocol, beta: float, key, mixing: str = "step", shared: bool = False,
            slots: int | None = SLOTS, devices=None, longest_first: bool = True) -> Labelled:
    """One round's labelled walks: ``policy`` (with ``params``) and the window teacher in one jitted program over every
    scenario (see the module docstring); ``key`` a PRNG key (or its raw u32[2] data). ``shared``: the learner
    is a planner agent whose carry is ``(WindowState, ...)`` with the settings ``window``: the teacher reads that
    window instead of keeping its own (the same labels, half the work). ``slots``: the walks go through that many
    agents at a time (a finished walk's slot takes the next scenario: the same labelled steps, far fewer idle
    slots); None: one scan over every scenario at once (the records of finished walks' steps are then their frozen
    states, not zeros; :func:`to_steps` reads the active steps only, the same either way). ``devices`` (default: this
    process's local devices): the scenarios are split over them, each device streaming its slice through its own
    ``slots``; every walk is keyed by its index in the round, so the labels are the same bit for bit on any number of
    devices. ``longest_first``: the problems with the most A* steps start first (:func:`_longest_first`; False: in
    their order, for benchmarks), the same labels either way."""
    if mixing not in MIXINGS:
        raise ValueError(f"mixing {mixing!r} is not one of {', '.join(MIXINGS)}")
    num_steps = loop_length(protocol, scenarios)
    key = jax.random.wrap_key_data(jnp.asarray(key_data(key, "device teacher"), jnp.uint32))
    mesh = make_mesh(devices)
    steps = np.asarray(scenarios.astar_steps)
    index = _longest_first(steps if longest_first else np.zeros_like(steps), mesh.size)
    rows = np.maximum(index, 0).astype(np.int32)  # a padding row (-1) repeats scenario 0; its records are dropped
    out = _sharded_program(params, bank, scenarios.take(rows), rows, key, jnp.float32(beta), policy=policy,
                           window=window.validate(), protocol=protocol, num_steps=num_steps, mixing=mixing,
                           shared=bool(shared), slots=None if slots is None else int(slots), mesh=mesh)
    real = index >= 0
    order = np.argsort(index[real], kind="stable")  # back to scenario order
    return Labelled(*(np.asarray(a)[real][order] for a in out))


def _longest_first(astar_steps: np.ndarray, devices: int) -> np.ndarray:
    """i64[devices * per_device]: the scenario each position of the sharded batch holds (-1: padding), ``per_device``
    consecutive positions a device. The longest problems (most A* steps, so the longest budgets) go first and are
    dealt round-robin to the devices: each device's slots start on its longest walks and end on short ones, instead
    of one long walk running alone at the end (a walk's labels do not depend on where it runs: its key is its row)."""
    n = len(astar_steps)
    order = np.argsort(-astar_steps.astype(np.int64), kind="stable")
    per_device = -(-n // devices)
    index = np.full((devices, per_device), -1, np.int64)
    for d in range(devices):
        part = order[d::devices]
        index[d, :len(part)] = part
    return index.reshape(-1)


class StepArrays(NamedTuple):
    """Labelled steps, walk after walk (the fields of :class:`jaxnav.training.dagger.Steps`)."""

    obs: np.ndarray  # f32[S, 11]
    action: np.ndarray  # i32[S]: the teacher's label
    path_start: np.ndarray  # bool[S]


def to_steps(labelled: Labelled) -> StepArrays:
    """The labelled steps of every walk, walk after walk: the active steps of each agent in time order, a path start at
    each walk's first step. A walk that starts on its goal has none."""
    active = labelled.active
    first = active & (np.cumsum(active, axis=1) == 1)
    return StepArrays(labelled.obs[active].astype(np.float32), labelled.label[active].astype(np.int32), first[active])


__all__ = ["Labelled", "MIXINGS", "StepArrays", "collect", "to_steps"]
