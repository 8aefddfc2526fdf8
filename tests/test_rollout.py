"""The batched rollout against the sequential NumPy reference, step for step; sharding; trace counts."""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.agents.config import ModelConfig
from jaxnav.agents.networks import init_params, make_policy
from jaxnav.errors import JaxnavError
from jaxnav.maps.mapio import GridMap
from jaxnav.sim import rollout as rollout_mod
from jaxnav.sim.bank import ScenarioBatch, build_bank
from jaxnav.sim.outcome import Outcome
from jaxnav.sim.policy import Policy
from jaxnav.sim.rollout import rollout
from jaxnav.sim.rules import Protocol
from jaxnav.testing.networks import numpy_policy
from jaxnav.testing.paths import astar_python
from jaxnav.testing.rollout import rollout_reference

REPO = Path(__file__).resolve().parents[1]
MOVE_ANGLES = (np.arange(8) * (math.pi / 4)).astype(np.float32)

PROTOCOLS = {
    "strict": Protocol.strict(),
    "strict-argmax": Protocol.strict(move_rule="argmax"),
    "paper": Protocol.paper(budget_steps=60),
    "paper-masked": Protocol.paper("masked", budget_steps=60),
}


# ---------------------------------------------------------------------------- agents: JAX and NumPy twins


def _greedy_apply(params, carry, obs, key):
    return carry, jnp.cos(obs[8] - jnp.asarray(MOVE_ANGLES))


def _greedy_np(carry, obs):
    return carry, np.cos(np.float32(obs[8]) - MOVE_ANGLES)


GREEDY = Policy("greedy", lambda: (), _greedy_apply)


def _spinner_apply(params, carry, obs, key):
    """Goal-seeking plus a bonus on a move that turns with a step counter (an i32 carry)."""
    bonus = 0.5 * (jnp.arange(8) == (carry * 3) % 8).astype(jnp.float32)  # 0.5: never an exact tie
    return carry + 1, jnp.cos(obs[8] - jnp.asarray(MOVE_ANGLES)) + bonus


def _spinner_np(carry, obs):
    bonus = np.float32(0.5) * (np.arange(8) == (carry * 3) % 8).astype(np.float32)
    return carry + 1, np.cos(np.float32(obs[8]) - MOVE_ANGLES) + bonus


SPINNER = Policy("spinner", lambda: jnp.zeros((), jnp.int32), _spinner_apply)

LSTM_CFG = ModelConfig()


@functools.cache
def lstm_params(seed: int = 0, scale: float = 4.0):
    """Random LSTM weights, scaled up so that the agent's choices vary from step to step."""
    return jax.tree_util.tree_map(lambda a: a * scale, init_params(LSTM_CFG, jax.random.key(seed)))


def agent(name: str):
    """``(policy, params, init_carry_np, apply_np)``."""
    if name == "greedy":
        return GREEDY, {}, lambda: (), _greedy_np
    if name == "spinner":
        return SPINNER, {}, lambda: 0, _spinner_np
    params = lstm_params()
    init_np, apply_np = numpy_policy(LSTM_CFG, params)
    return make_policy(LSTM_CFG), params, init_np, apply_np


# ---------------------------------------------------------------------------- fixtures


def random_world(seed: int = 3, per_map: int = 8):
    """Three random maps of different sizes in one bank, and reachable scenarios on each."""
    rng = np.random.default_rng(seed)
    maps, rows = [], []
    for m, (h, w) in enumerate([(7, 9), (10, 6), (12, 12)]):
        blocked = rng.random((h, w)) < 0.25
        maps.append(blocked)
        free = np.argwhere(~blocked)
        found = 0
        while found < per_map:
            s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
            if found == 0:
                g = s  # one start-on-goal problem per map
            length, _, cells = astar_python(blocked, s, g)
            if math.isfinite(length):
                rows.append((m, s, g, length, len(cells) - 1))
                found += 1
    bank = build_bank([GridMap(f"r{m}", b) for m, b in enumerate(maps)])
    batch = ScenarioBatch(
        map_index=np.array([r[0] for r in rows], np.int32),
        start=np.array([r[1] for r in rows], np.int32),
        goal=np.array([r[2] for r in rows], np.int32),
        optimal=np.array([r[3] for r in rows], np.float32),
        astar_steps=np.array([r[4] for r in rows], np.int32),
    )
    return maps, bank, batch


@pytest.fixture(scope="module")
def world():
    return random_world()


ENDS = ("success", "collision", "timeout", "steps", "length")  # how each walk ended


def fields(res: Outcome, names=(*ENDS, "cells")) -> list:
    """The per-problem arrays ``names`` of a rollout's outcome."""
    return [getattr(res, k) for k in names]


def assert_matches_reference(res: Outcome, episodes, label: str):
    for i, ep in enumerate(episodes):
        where = f"{label}, scenario {i}"
        assert (bool(res.success[i]), bool(res.collision[i]), bool(res.timeout[i])) == \
            (ep.success, ep.collision, ep.timeout), where
        assert int(res.steps[i]) == ep.steps, where
        assert float(res.length[i]) == pytest.approx(ep.length, abs=1e-4), where
        if res.cells is not None:
            np.testing.assert_array_equal(res.cells[i, : ep.steps + 1], np.array(ep.cells), err_msg=where)
            assert (res.cells[i, ep.steps:] == res.cells[i, ep.steps]).all(), f"{where}: not frozen"


# ---------------------------------------------------------------------------- tests


@pytest.mark.parametrize("agent_name", ["greedy", "spinner", "lstm"])
def test_batched_equals_reference_step_for_step(world, agent_name):
    maps, bank, batch = world
    policy, params, init_np, apply_np = agent(agent_name)
    totals = np.zeros(3, int)
    for label, proto in PROTOCOLS.items():
        res = rollout(policy, params, bank, batch, proto, record_cells=True)
        assert res.cells.shape == (len(batch), rollout_mod.loop_length(proto, batch) + 1, 2)
        episodes = rollout_reference(init_np, apply_np, maps, batch, proto)
        assert_matches_reference(res, episodes, f"{agent_name}/{label}")
        totals += [res.success.sum(), res.collision.sum(), res.timeout.sum()]
    # the comparison covered every way an episode ends
    assert (totals > 0).all(), totals


def test_while_loop_and_chunks_equal_scan_and_max_steps_cuts_budgets(world):
    maps, bank, batch = world
    policy, params, init_np, apply_np = agent("lstm")
    proto = PROTOCOLS["paper-masked"]
    scan = rollout(policy, params, bank, batch, proto, loop="scan")
    whole = rollout(policy, params, bank, batch, proto, loop="while")
    chunked = rollout(policy, params, bank, batch, proto, chunk=7)  # 24 scenarios: 4 chunks of 6
    assert rollout_mod._layout(len(batch), 1, 7) == (4, 24)
    for a, b, c in zip(*(fields(o, ENDS) for o in (scan, whole, chunked))):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    cut = rollout(policy, params, bank, batch, proto, max_steps=5)
    assert int(cut.steps.max()) <= 5 and cut.timeout.any()
    assert_matches_reference(cut, rollout_reference(init_np, apply_np, maps, batch, proto, max_steps=5), "max_steps")


@pytest.mark.parametrize("slots", [1, 5, 64])
def test_stream_loop_equals_the_reference_and_the_scan_for_any_slot_count(world, slots):
    """``loop="stream"`` (a slot takes the next scenario once its agent is done) gives every scenario the walk of the
    NumPy reference rollout and of the scan, cells included, under every protocol; a sampling agent draws the same
    moves (each agent's key at its own step), whatever the slot count (1: one at a time; 64: all at once)."""
    from jaxnav.sim.policy import sampling

    maps, bank, batch = world
    policy, params, init_np, apply_np = agent("lstm")
    for label, proto in PROTOCOLS.items():
        res = rollout(policy, params, bank, batch, proto, record_cells=True, loop="stream", slots=slots)
        assert_matches_reference(res, rollout_reference(init_np, apply_np, maps, batch, proto), f"stream/{label}")
        plain = rollout(policy, params, bank, batch, proto, loop="stream", slots=slots)
        for a, b in zip(fields(res, ENDS), fields(plain, ENDS)):
            np.testing.assert_array_equal(a, b)
    sampler, proto = sampling(policy), PROTOCOLS["strict"]
    scan = rollout(sampler, params, bank, batch, proto, record_cells=True, key=jax.random.key(5))
    stream = rollout(sampler, params, bank, batch, proto, record_cells=True, key=jax.random.key(5), loop="stream",
                     slots=slots)
    for a, b in zip(fields(scan), fields(stream)):
        np.testing.assert_array_equal(a, b)
    other = rollout(sampler, params, bank, batch, proto, record_cells=True, key=jax.random.key(6), loop="stream",
                    slots=slots)
    assert not np.array_equal(other.cells, stream.cells)  # the key matters: the test can fail
    if slots == 5:  # the queue in row order instead of longest budgets first: the same walks
        assert len(np.unique(np.asarray(batch.astar_steps))) > 1  # the two orders differ
        rows_order = rollout(sampler, params, bank, batch, proto, record_cells=True, key=jax.random.key(5),
                             loop="stream", slots=slots, longest_first=False)
        for a, b in zip(fields(scan), fields(rows_order)):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(JaxnavError, match="slots must be a positive integer, got 0"):
        rollout(policy, params, bank, batch, proto, loop="stream", slots=0)


def test_rollout_traces_once_per_shape(world):
    _, bank, batch = world
    proto = Protocol.strict(budget_steps=20)
    before = rollout_mod.TRACE_COUNT
    for seed in range(3):  # new weights and new scenarios of the same count: one trace
        params = lstm_params(seed)
        sub = batch.take(np.random.default_rng(seed).permutation(len(batch)))
        rollout(make_policy(LSTM_CFG), params, bank, sub, proto)
    assert rollout_mod.TRACE_COUNT - before == 1
    rollout(make_policy(LSTM_CFG), lstm_params(0), bank, batch.take(np.arange(5)), proto)
    assert rollout_mod.TRACE_COUNT - before == 2  # a new batch size is a new shape


def test_rollout_on_a_dao_map(movingai):
    from jaxnav.maps.mapio import load_pair
    from jaxnav.sim.bank import pack

    grid, scen = load_pair(movingai / "dao" / "arena.map.scen")
    bank, batch = pack([(grid, scen.take(np.arange(0, len(scen), max(1, len(scen) // 12))[:12]))])
    policy, params, init_np, apply_np = agent("lstm")
    proto = Protocol.strict()
    res = rollout(policy, params, bank, batch, proto, record_cells=True)
    assert_matches_reference(res, rollout_reference(init_np, apply_np, [grid.blocked], batch, proto), "arena")


def four_device_check() -> None:
    """Run in a subprocess with 4 forced host devices: the sharded run equals the one-device run."""
    devices = jax.local_devices()
    assert len(devices) == 4, devices
    _, bank, batch = random_world(seed=5, per_map=10)  # 30 scenarios: padded to 32
    assert len(batch) % 4
    policy, params, _, _ = agent("lstm")
    for proto, record in ((PROTOCOLS["strict"], True), (PROTOCOLS["paper"], False)):  # scan and while loops
        many = rollout(policy, params, bank, batch, proto, record_cells=record)
        one = rollout(policy, params, bank, batch, proto, record_cells=record, devices=devices[:1])
        assert many.success.any() and (many.cells is not None) == record
        for field in Outcome.PER_PROBLEM:
            a, b = getattr(many, field), getattr(one, field)
            assert (a is None) == (b is None), field
            if a is not None:
                np.testing.assert_array_equal(a, b)
    print("four-device run equals one-device run")


def test_sharded_over_four_devices_equals_one_device():
    from conftest import xla_env

    env = xla_env({**os.environ, "JAX_PLATFORMS": "cpu"}, devices=4)
    code = "import sys; sys.path.insert(0, 'tests'); import test_rollout; test_rollout.four_device_check()"
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "equals one-device run" in proc.stdout


def test_dataset_features_equal_simulator_features(movingai):
    """Replaying the dataset's labelled paths through the environment sees the dataset's observations."""
    from jaxnav.data.streams import build_stream
    from jaxnav.maps.mapio import load_pair
    from jaxnav.sim.bank import pack
    from jaxnav.sim.rules import observe_state, reset, step

    pairs = [load_pair(movingai / "dao" / name) for name in ("arena.map.scen", "lak110d.map.scen")]
    stream = build_stream(pairs, 400, 40.0, "field", np.random.default_rng(0))
    begin, end = stream.path_bounds()
    if stream.last_path_cut:
        begin, end = begin[:-1], end[:-1]
    bank, _ = pack([(g, s.take(slice(0, 1))) for g, s in pairs], astar_steps=[np.zeros(1)] * 2)
    index = np.array([bank.index_of(stream.map_names[m]) for m in stream.map_index[begin]], np.int32)
    rows = ScenarioBatch(map_index=index, start=stream.pos[begin], goal=stream.goal[begin],
                         optimal=np.zeros(len(begin), np.float32), astar_steps=(end - begin).astype(np.int32))
    proto = Protocol.strict()
    state = jax.jit(jax.vmap(reset, in_axes=(None, 0, None)), static_argnums=2)(bank, rows, proto)
    observe = jax.jit(jax.vmap(observe_state, in_axes=(None, 0)))
    advance = jax.jit(jax.vmap(step, in_axes=(None, 0, 0, None)), static_argnums=3)
    lengths = end - begin
    for t in range(int(lengths.max())):
        live = np.flatnonzero(lengths > t)
        obs = np.asarray(observe(bank, state))
        np.testing.assert_array_equal(obs[live], stream.obs[begin[live] + t], err_msg=f"step {t}")
        action = np.zeros(len(begin), np.int32)
        action[live] = stream.action[begin[live] + t]
        state = advance(bank, state, jnp.asarray(action), proto)  # finished agents are frozen
    assert np.asarray(state.success).all() and (np.asarray(state.steps) == lengths).all()
