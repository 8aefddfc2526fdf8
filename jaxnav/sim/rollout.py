"""Batched online rollout of any recurrent policy: a loop over time, ``vmap`` over scenarios,
the scenario batch split across devices.

:func:`rollout` is the one entry point. It is jitted once, here at the edge, with the policy,
the protocol, the loop length and the loop kind static; the parameters, the bank and the
scenarios are traced, so a new set of weights or scenarios of the same count never
recompiles. The loop length is the largest step budget of the batch rounded up to a multiple
of :data:`STEP_BUCKET`, so batches with similar budgets share one compiled program.

Finished agents are frozen by :func:`jaxnav.sim.rules.step`. The default loop is a
``lax.while_loop`` that stops as soon as every agent of a device's shard is done; with
``record_cells`` a ``lax.scan`` records every position (frozen agents repeat their last cell).
``loop="stream"`` steps a device's scenarios through ``slots`` agents at a time instead (:func:`_stream_loop`): a slot
whose agent is done takes the next scenario at once, so the work is the steps the agents take, not the batch times
its longest budget; each scenario's outcome is the one the other loops give, bit for bit (its key at its own step
``t`` is the same; tested).

Devices: the batch is padded (with copies of its first scenario, dropped from the results)
and split over a 1-D mesh (``shard_map``; each device rolls out its own slice against its
replicated copy of the bank and the parameters, with no communication); a slice larger than
:data:`CHUNK` agents runs as equal sequential chunks (``lax.map``), which keeps the working
set in cache. One CPU counts as one device; ``XLA_FLAGS=--xla_force_host_platform_device_count=K``
(set before jax is imported) splits it into K, one thread each, to use K cores. Several processes
(:func:`jaxnav.sim.distributed.initialize` in each, e.g. ``python -m jaxnav.evaluate --coordinator HOST:PORT
--num-processes N --process-id I``): :func:`rollout` then rolls out this process's slice of the scenarios
(:func:`jaxnav.sim.distributed.process_rows`) on its local devices and gathers every process's results
(:func:`jaxnav.sim.distributed.gather_rows`), so each process returns the whole batch's outcome, equal to one
process's (tested on localhost). Passing ``devices`` turns this off (local work only). With several devices, pass the
bank through :func:`replicate` once so repeated calls do not copy it to every device again.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxnav.errors import JaxnavError
from jaxnav.sim.bank import MapBank, ScenarioBatch
from jaxnav.sim.outcome import Outcome
from jaxnav.sim.policy import Policy, key_data, restart_where
from jaxnav.sim.rules import EnvState, Protocol, choose_action, legal_moves, observe_state, reset, step, step_budget

STEP_BUCKET = 64  # the loop length is rounded up to a multiple of this
CHUNK = 2048  # a device rolls out at most this many agents at once (sequential chunks beyond)
# loop="stream": the agents a device steps at once, by default. Fewer slots idle less behind the last long walk, more
# amortize the loop's per-step cost; with 64 the streamed rollout of problems of every length is 4-7x the while loop
# for the paper LSTM and the window planner alike (benchmarks/README.md, "Streaming the problems through slots")
SLOTS = 64
LOOPS = ("while", "scan", "stream")
AXIS = "scenarios"

# How many times the rollout program has been traced (for the trace-count test).
TRACE_COUNT = 0


# The keys of the rollout program's record (a dict of device arrays [N_padded, ...]; "cells" only when recorded):
# :func:`host_outcome` reads it into an :class:`~jaxnav.sim.outcome.Outcome`.
RECORD = ("success", "collision", "timeout", "steps", "length", "cells")


def _record(state: EnvState, cells) -> dict:
    """The program's record of the final states (and the cells i32[N, T + 1, 2], if recorded)."""
    out = {"success": state.success, "collision": state.collision, "timeout": state.timeout, "steps": state.steps,
           "length": state.length}
    return out if cells is None else {**out, "cells": cells}


def host_outcome(record: dict, n: int, agent: str = "") -> Outcome:
    """The :class:`~jaxnav.sim.outcome.Outcome` of the first ``n`` rows of a rollout program's record (the padded
    rows dropped): ``success``, ``collision``, ``timeout`` bool[N], ``steps`` i32[N], ``length`` f32[N] and, if
    recorded, ``cells`` i32[N, T + 1, 2] (a finished walk's last cell repeated after it)."""
    return Outcome(agent=agent, **{k: np.asarray(record[k])[:n] for k in RECORD if k in record})


def loop_length(protocol: Protocol, scenarios: ScenarioBatch, max_steps: int | None = None) -> int:
    """The static loop length: ``max_steps`` if given, else the largest budget rounded up to :data:`STEP_BUCKET`."""
    if max_steps is not None:
        if int(max_steps) != max_steps or max_steps < 1:
            raise JaxnavError(f"max_steps must be a positive integer, got {max_steps}")
        return int(max_steps)
    budgets = step_budget(protocol, np.asarray(scenarios.astar_steps), xp=np)
    longest = max(int(budgets.max(initial=0)), 1)
    return -(-longest // STEP_BUCKET) * STEP_BUCKET


def broadcast_rows(tree, n: int):
    """Every leaf of ``tree`` (one agent's) repeated over ``n`` agents: [n, ...]."""
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), tree)


def _agent_step(policy: Policy, protocol: Protocol, params, bank: MapBank, t, state: EnvState, carry, agent_key):
    """One agent, one step ``t``: observe, ask the policy (this agent's key for this step), choose the move by the
    protocol's rule, step the environment."""
    with jax.named_scope("simulator"):  # the scopes name the kernels in a profile (benchmarks/kernel_profile.py)
        obs = observe_state(bank, state, protocol.range_cap)
    carry, logits = policy.apply(params, carry, obs, jax.random.fold_in(agent_key, t))
    with jax.named_scope("simulator"):
        legal = legal_moves(bank, state, protocol, obs)
        action = choose_action(logits, legal, protocol.move_rule)
        return step(bank, state, action, protocol, legal), carry


def agent_keys(key, rows):
    """u32[N, 2]: one PRNG key per agent, ``fold_in(key, row)`` of its scenario row (i32[N]): the same for a
    scenario however the batch is padded, split over devices or chunked."""
    return jax.vmap(lambda r: jax.random.fold_in(key, r))(rows)


def start_states(bank: MapBank, scenarios: ScenarioBatch, protocol: Protocol, num_steps: int) -> EnvState:
    """The batched start states, each budget cut to the loop length."""
    state = jax.vmap(reset, in_axes=(None, 0, None))(bank, scenarios, protocol)
    budget = jnp.minimum(state.budget, num_steps)
    timeout = ~state.success & (budget <= 0)
    return state.replace(budget=budget, timeout=timeout, done=state.success | timeout)


def _scan_loop(batch_step, state, carry, num_steps: int, record_cells: bool, unroll: int):
    """``num_steps`` steps (finished agents frozen); with ``record_cells`` also i32[T, N, 2] positions."""
    def body(loop_carry, t):
        state, carry = batch_step(t, *loop_carry)
        return (state, carry), (state.pos if record_cells else None)

    steps = jnp.arange(num_steps, dtype=jnp.int32)
    (state, _), path = jax.lax.scan(body, (state, carry), steps, unroll=unroll)
    return state, path


def _while_loop(batch_step, state, carry, num_steps: int):
    """Steps until every agent is done or ``num_steps`` have passed."""
    def cond(loop_carry):
        t, state, _ = loop_carry
        return (t < num_steps) & ~jnp.all(state.done)

    def body(loop_carry):
        t, state, carry = loop_carry
        return (t + 1, *batch_step(t, state, carry))

    _, state, _ = jax.lax.while_loop(cond, body, (jnp.zeros((), jnp.int32), state, carry))
    return state


def next_rows(done, row, nxt, n: int):
    """The streaming rule, one step (:func:`_stream_loop`, DAgger's device teacher): the slots whose walk is done
    (``done`` bool[S]) take the next rows ``nxt, nxt + 1, ...`` in slot order while rows remain, the others idle.
    ``row`` i32[S]: each slot's row (-1: idle); ``nxt`` i32[]: the first row not taken yet, of ``n``. Returns
    ``(refill bool[S], taken i32[S] the row each refilled slot takes, clipped to a valid row, row', nxt')``."""
    done_i = done.astype(jnp.int32)
    new = nxt + jnp.cumsum(done_i) - 1
    refill = done & (new < n)
    row = jnp.where(done, jnp.where(refill, new, -1), row)
    return refill, jnp.minimum(new, n - 1), row, jnp.minimum(nxt + jnp.sum(done_i), n)


def take_rows(tree, idx):
    """Every leaf of ``tree`` [N, ...] at rows ``idx`` i32[S]."""
    return jax.tree_util.tree_map(lambda a: a[idx], tree)


def where_rows(mask, a, b):
    """Per leaf, ``a`` where ``mask`` (bool[S]) else ``b`` (leaves [S, ...])."""
    return jax.tree_util.tree_map(lambda x, y: jnp.where(mask.reshape(mask.shape + (1,) * (x.ndim - 1)), x, y), a, b)


def _stream_loop(agent_step, policy: Policy, start: EnvState, keys, slots: int, num_steps: int,
                 record_cells: bool, longest_first: bool = True):
    """Every scenario of ``start`` (EnvState[N], the start states) stepped through ``slots`` agents: a slot steps its
    agent at the agent's own step ``t`` (its steps taken so far: the loop step of the other loops while it is not
    done), and once the agent is done its state is written to the scenario's row and the slot takes the next
    scenario of the queue (its start state, a fresh carry), until none is left. Returns the final EnvState[N] and,
    with ``record_cells``, the cells i32[N, T + 1, 2] as the scan loop records them (each position written at its
    step, a finished walk's last cell repeated after it).

    Every scenario's budget is at most the loop length, so each is done within that many steps of being taken; the
    loop ends when every slot is idle. The scenarios are taken longest budget first (a stable order: equal budgets
    keep their rows' order), so the slots end on short walks instead of one long walk running alone at the end; each
    keeps its own key and its results go back to its row, so the order changes nothing but the time
    (``longest_first=False``: in row order, for benchmarks). The slots hold queue positions; the row of a position
    is ``order[position]``, so results are written at their rows directly (no permuted copy of the records)."""
    n = start.done.shape[0]
    s = min(slots, n)
    # i32[N]: the queue, the row of each position (longest budget first)
    order = (jnp.argsort(-start.budget, stable=True).astype(jnp.int32) if longest_first
             else jnp.arange(n, dtype=jnp.int32))
    init = policy.init_carry()
    vmapped = jax.vmap(agent_step, in_axes=(0, 0, 0, 0))

    def cond(loop_carry):
        return jnp.any(loop_carry[2] >= 0)

    def body(loop_carry):
        state, carry, queued, nxt, final, cells = loop_carry  # queued: each slot's queue position (-1: idle)
        row = jnp.where(queued >= 0, order[jnp.maximum(queued, 0)], -1)
        moving = ~state.done & (queued >= 0)
        state, carry = vmapped(state.steps, state, carry, keys[jnp.maximum(row, 0)])
        if record_cells:  # the position after this step, at the walk's own step
            cells = cells.at[jnp.where(moving, row, n), state.steps].set(state.pos, mode="drop")
        done = state.done & (queued >= 0)
        final = jax.tree_util.tree_map(lambda f, x: f.at[jnp.where(done, row, n)].set(x, mode="drop"), final, state)
        refill, taken, queued, nxt = next_rows(done, queued, nxt, n)
        state = where_rows(refill, take_rows(start, order[taken]), state)
        carry = restart_where(refill, init, carry)
        return state, carry, queued, nxt, final, cells

    first = jnp.arange(s, dtype=jnp.int32)
    cells = jnp.broadcast_to(start.pos[:, None], (n, num_steps + 1, 2)) if record_cells else None
    loop_carry = (take_rows(start, order[first]), broadcast_rows(init, s), first, jnp.int32(s), start, cells)
    *_, final, cells = jax.lax.while_loop(cond, body, loop_carry)
    if record_cells:  # after its last step a walk stays where it ended
        after = jnp.arange(num_steps + 1, dtype=jnp.int32)[None, :] > final.steps[:, None]
        cells = jnp.where(after[..., None], final.pos[:, None], cells)
    return final, cells


def _chunk_rollout(policy, protocol, num_steps, record_cells, loop, unroll, params, bank, key, chunk, slots=None,
                   longest_first=True):
    """The rollout of one chunk of ``(scenarios, rows)``, all agents at once (batched with vmap)."""
    scenarios, rows = chunk
    state = start_states(bank, scenarios, protocol, num_steps)
    keys = agent_keys(key, rows)
    agent_step = functools.partial(_agent_step, policy, protocol, params, bank)
    vmapped = jax.vmap(agent_step, in_axes=(None, 0, 0, 0))

    def batch_step(t, state, carry):
        return vmapped(t, state, carry, keys)
    if loop == "stream":  # the slots carry their own agents' state
        state, cells = _stream_loop(agent_step, policy, state, keys, slots, num_steps, record_cells, longest_first)
        return _record(state, cells)
    carry = broadcast_rows(policy.init_carry(), scenarios.map_index.shape[0])
    cells = None
    if loop == "scan":
        state, path = _scan_loop(batch_step, state, carry, num_steps, record_cells, unroll)
        if record_cells:
            start = jnp.asarray(scenarios.start, jnp.int32)[None]
            cells = jnp.concatenate([start, path], axis=0).transpose(1, 0, 2)  # i32[N, T + 1, 2]
    else:
        state = _while_loop(batch_step, state, carry, num_steps)
    return _record(state, cells)


def _shard_rollout(settings, chunks: int, params, bank, key, scenarios, rows):
    """One device's slice: ``chunks`` equal chunks rolled out one after another (``lax.map``)."""
    *settings, slots, longest_first = settings
    run = functools.partial(_chunk_rollout, *settings, params, bank, key, slots=slots, longest_first=longest_first)
    if chunks == 1:
        return run((scenarios, rows))
    split = jax.tree_util.tree_map(lambda a: a.reshape((chunks, -1) + a.shape[1:]), (scenarios, rows))
    out = jax.lax.map(run, split)
    return jax.tree_util.tree_map(lambda a: a.reshape((-1,) + a.shape[2:]), out)


@functools.partial(jax.jit, static_argnames=("policy", "protocol", "num_steps", "record_cells", "loop", "unroll",
                                             "chunks", "mesh", "slots", "longest_first"))
def _rollout_program(params, bank, key, scenarios, rows, *, policy, protocol, num_steps, record_cells, loop, unroll,
                     chunks, mesh, slots=None, longest_first=True):
    """The whole batched rollout as one program, split over ``mesh``'s devices."""
    global TRACE_COUNT
    TRACE_COUNT += 1
    settings = (policy, protocol, num_steps, record_cells, loop, unroll, slots, longest_first)
    shard = functools.partial(_shard_rollout, settings, chunks)
    out_specs = {k: P(AXIS) for k in RECORD if record_cells or k != "cells"}
    return jax.shard_map(shard, mesh=mesh, in_specs=(P(), P(), P(), P(AXIS), P(AXIS)), out_specs=out_specs,
                         check_vma=False)(params, bank, key, scenarios, rows)


def make_mesh(devices=None) -> Mesh:
    """A 1-D mesh over ``devices`` (default: this process's local devices)."""
    devices = jax.local_devices() if devices is None else list(devices)
    return Mesh(np.asarray(devices), (AXIS,))


def replicate(tree, devices=None):
    """``tree`` (a bank, parameters) copied once onto every device of the mesh; :func:`rollout`
    then uses it in place instead of copying it again on each call."""
    return jax.device_put(tree, NamedSharding(make_mesh(devices), P()))


def _layout(n: int, devices: int, chunk: int) -> tuple[int, int]:
    """``(chunks per device, padded N)``: the fewest chunks of at most ``chunk`` agents per device."""
    per_device = -(-n // devices)
    chunks = max(1, -(-per_device // chunk))
    size = -(-per_device // chunks)
    return chunks, devices * chunks * size


def _pad(scenarios: ScenarioBatch, total: int) -> ScenarioBatch:
    """``scenarios`` padded to ``total`` rows with copies of row 0 (their results are dropped)."""
    n = len(scenarios)
    extra = total - n
    if extra == 0:
        return scenarios
    index = np.concatenate([np.arange(n), np.zeros(extra, np.int64)])
    return scenarios.take(index)


def rollout(policy: Policy, params, bank: MapBank, scenarios: ScenarioBatch, protocol: Protocol,
            max_steps: int | None = None, record_cells: bool = False, *, key=None, devices=None,
            loop: str | None = None, unroll: int = 1, chunk: int = CHUNK, rows=None,
            slots: int = SLOTS, longest_first: bool = True) -> Outcome:
    """Roll ``policy`` out on every scenario at once: the :class:`~jaxnav.sim.outcome.Outcome` of each (host arrays,
    ``agent`` the policy's name).

    ``key``: the PRNG key of a stochastic policy (default ``PRNGKey(0)``): agent ``i`` gets
    ``fold_in(key, rows[i])`` and at step ``t`` ``fold_in(that, t)`` (``rows`` default ``arange(N)``),
    so every agent draws independently and its draws do not depend on the devices or the chunking.

    ``max_steps`` overrides the loop length (budgets longer than it are cut to it);
    ``record_cells`` also records the walks (``cells`` i32[N, T + 1, 2], T the loop length); ``devices`` defaults to
    the local devices; ``loop`` is ``"while"`` (default; stops when all are done),
    ``"scan"`` (always used with ``record_cells``) or ``"stream"`` (``slots`` agents a device at a time, a finished
    one replaced by the next scenario, the longest budgets first unless ``longest_first`` is False: the same
    outcomes, less work when budgets or walks differ in length);
    ``unroll`` is the scan's unroll factor; ``chunk`` the most agents a device steps at once with the other loops (more
    run as sequential chunks: a smaller working set stays in cache).
    """
    n = len(scenarios)
    if n == 0:
        raise JaxnavError("rollout needs at least one scenario")
    if devices is None and jax.process_count() > 1:
        return _rollout_processes(policy, params, bank, scenarios, protocol, max_steps, record_cells, key=key,
                                  loop=loop, unroll=unroll, chunk=chunk, slots=slots, longest_first=longest_first)
    compiled, args = lower_rollout(policy, params, bank, scenarios, protocol, max_steps, record_cells, key=key,
                                   devices=devices, loop=loop, unroll=unroll, chunk=chunk, rows=rows, compile=False,
                                   slots=slots, longest_first=longest_first)
    return host_outcome(compiled(*args), n, policy.name)


def _rollout_processes(policy: Policy, params, bank: MapBank, scenarios: ScenarioBatch, protocol: Protocol,
                       max_steps, record_cells, **kw) -> Outcome:
    """:func:`rollout` across ``jax.process_count()`` processes: this process's slice of the scenarios on its
    local devices, one loop length for all, the results gathered on every process in scenario order."""
    from jaxnav.sim import distributed

    n = len(scenarios)
    num_steps = loop_length(protocol, scenarios, max_steps)
    rows = distributed.process_rows(n)
    mine = scenarios.take(rows if rows.size else np.zeros(1, np.int64))  # a process with no row runs row 0
    local = rollout(policy, params, bank, mine, protocol, num_steps, record_cells, devices=jax.local_devices(),
                    rows=rows if rows.size else np.zeros(1, np.int64), **kw)
    record = {k: getattr(local, k)[: rows.size] for k in RECORD if getattr(local, k) is not None}
    return host_outcome(distributed.gather_rows(record, n), n, policy.name)


def lower_rollout(policy: Policy, params, bank: MapBank, scenarios: ScenarioBatch, protocol: Protocol,
                  max_steps: int | None = None, record_cells: bool = False, *, key=None, devices=None,
                  loop: str | None = None, unroll: int = 1, chunk: int = CHUNK, rows=None, compile: bool = True,
                  slots: int = SLOTS, longest_first: bool = True):
    """``(compiled, args)``: the rollout program compiled ahead of time (to time compiling apart
    from running); ``compiled(*args)`` returns the padded, device-resident record (a dict of :data:`RECORD`'s
    arrays; :func:`host_outcome` reads it).

    Same arguments as :func:`rollout`; ``compile=False`` gives the jitted function instead
    (compiled on first call, cached across calls).
    """
    loop = loop or ("scan" if record_cells else "while")
    if loop not in LOOPS:
        raise JaxnavError(f"loop {loop!r} is not one of {', '.join(LOOPS)}")
    if record_cells and loop == "while":
        raise JaxnavError("record_cells needs loop='scan' or 'stream'")
    if int(chunk) < 1:
        raise JaxnavError(f"chunk must be a positive integer, got {chunk}")
    if isinstance(slots, bool) or not isinstance(slots, (int, np.integer)) or slots < 1:
        raise JaxnavError(f"slots must be a positive integer, got {slots!r}")
    num_steps = loop_length(protocol, scenarios, max_steps)
    mesh = make_mesh(devices)
    stream = loop == "stream"  # one chunk a device: its slots are the working set
    chunks, total = _layout(len(scenarios), mesh.size, len(scenarios) if stream else int(chunk))
    slots = int(slots) if stream else None
    longest_first = bool(longest_first) if stream else True  # only the stream has a queue
    replicated = NamedSharding(mesh, P())
    n = len(scenarios)
    rows = np.arange(n, dtype=np.int32) if rows is None else np.asarray(rows, np.int32).reshape(n)
    rows = np.concatenate([rows, np.full(total - n, rows[0], np.int32)])
    sharded = NamedSharding(mesh, P(AXIS))
    key = np.zeros(2, np.uint32) if key is None else key_data(key, "rollout")
    args = (jax.device_put(params, replicated), jax.device_put(bank, replicated),
            jax.device_put(key, replicated), jax.device_put(_pad(scenarios, total), sharded),
            jax.device_put(rows, sharded))
    program = functools.partial(_rollout_program, policy=policy, protocol=protocol, num_steps=num_steps,
                                record_cells=record_cells, loop=loop, unroll=int(unroll), chunks=chunks, mesh=mesh,
                                slots=slots, longest_first=longest_first)
    if not compile:
        return program, args
    lowered = _rollout_program.lower(*args, policy=policy, protocol=protocol, num_steps=num_steps,
                                     record_cells=record_cells, loop=loop, unroll=int(unroll), chunks=chunks,
                                     mesh=mesh, slots=slots, longest_first=longest_first)
    return lowered.compile(), args
