"""The memory agent (issue 10, lever 4): the map memory against its plain-Python twin, the exact goal offset,
the training-path features against stepping, the rollout against the NumPy reference, and a tiny run."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.agents import memory as M
from jaxnav.agents.config import ModelConfig
from jaxnav.agents.networks import init_carry_for, init_params, make_policy, param_count, sequence_logits
from jaxnav.errors import InputError
from jaxnav.maps.mapio import GridMap
from jaxnav.moves import DCOL, DROW, move_legal
from jaxnav.sim.bank import build_bank
from jaxnav.sim.rollout import rollout
from jaxnav.sim.rules import Protocol
from jaxnav.sim.sensing import initial_prev_action, observe, range_maps
from jaxnav.testing.memory import NumpyMemory, memory_facts_np
from jaxnav.testing.networks import numpy_policy
from jaxnav.testing.rollout import _observe_np, rollout_reference
from jaxnav.training import runs
from jaxnav.training import trainer as train
from jaxnav.training.trainer import make_sequences

SMALL = M.MemoryConfig(grid=12, crop=5, radius=4, visit_cap=3)  # a grid small enough that a walk wraps it
CFG = ModelConfig(kind="memory-lstm", hidden=6, extra_inputs=("goal-sincos",), memory=SMALL)


def random_walk(seed: int, steps: int, size: int = 26, density: float = 0.25, start_at_goal: bool = False):
    """``(blocked bool[H, W], obs f32[T, 11], goal)``: a random legal walk on a random map, with its observations
    (``start_at_goal``: the walk starts on the goal cell)."""
    rng = np.random.default_rng(seed)
    blocked = rng.random((size, size)) < density
    ranges = range_maps(blocked)
    free = np.argwhere(~blocked)
    r, c = free[rng.integers(len(free))]
    goal = (int(r), int(c)) if start_at_goal else tuple(free[rng.integers(len(free))])
    prev = int(initial_prev_action((r, c), goal))
    out = []
    for _ in range(steps):
        out.append(_observe_np(ranges[:, r, c], (r, c), goal, prev))
        legal = [k for k in range(8) if move_legal(blocked, r, c, k)]
        if not legal:
            break
        prev = int(rng.choice(legal))
        r, c = r + int(DROW[prev]), c + int(DCOL[prev])
    return blocked, np.stack(out), goal


@functools.cache
def _jit_step(cfg: M.MemoryConfig):
    return jax.jit(functools.partial(M.step_features, cfg))


def test_goal_offset_is_exact_up_to_1000_cells():
    """round(d sin a), round(d cos a) of the simulator's own f32 observation give back every offset exactly."""
    d = np.arange(-1000, 1001, dtype=np.int32)
    obs_of = jax.jit(jax.vmap(lambda goal: observe(jnp.zeros(8), jnp.zeros(2, jnp.int32), goal, 0)))
    offset = jax.jit(jax.vmap(M.offset_from_obs))
    for chunk in np.array_split(d, 4):
        goal = np.stack(np.meshgrid(chunk, d, indexing="ij"), axis=-1).reshape(-1, 2)
        got = np.asarray(offset(obs_of(jnp.asarray(goal))))
        np.testing.assert_array_equal(got, -goal)  # pos - goal, pos = (0, 0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_memory_update_equals_the_python_twin_on_random_walks(seed):
    _, obs, _ = random_walk(seed, 120, start_at_goal=seed == 2)
    mem = M.empty_memory(SMALL)
    twin = NumpyMemory(SMALL.grid, SMALL.crop, SMALL.radius, SMALL.visit_cap, goal_channel=seed == 2)
    goal_seen = 0
    for t, o in enumerate(obs):
        mem, feat = _jit_step(dataclasses.replace(SMALL, goal_channel=seed == 2))(mem, jnp.asarray(o))
        goal_seen += float(np.asarray(feat)[3 * 25 :].sum()) if seed == 2 else 0
        twin.update(o)
        np.testing.assert_array_equal(np.asarray(feat), twin.read(o), err_msg=f"step {t}")
    # the whole grid, slot by slot
    cell, visits, tag = (np.asarray(a) for a in mem)
    for (r, c), (where, state, count) in twin.slots.items():
        tile = ((where[0] // SMALL.grid) & 15) * 16 + ((where[1] // SMALL.grid) & 15)
        assert (cell[r, c], visits[r, c], tag[r, c]) == (state, count, tile), (r, c)
    untouched = np.ones_like(cell, bool)
    for r, c in twin.slots:
        untouched[r, c] = False
    assert not cell[untouched].any() and not visits[untouched].any()
    cells = [entry[0] for entry in twin.slots.values()]
    span = max(p[0] for p in cells) - min(p[0] for p in cells), max(p[1] for p in cells) - min(p[1] for p in cells)
    assert seed == 2 or max(span) >= SMALL.grid, "the walk never wrapped the grid: the test would not see slots reused"
    assert visits.max() > 1 and (cell == M.BLOCKED).any() and (cell == M.FREE).any()
    assert seed != 2 or goal_seen > 0, "the goal never came into the crop"


@pytest.mark.parametrize("seed", [3, 4])
def test_every_recorded_fact_is_true_on_the_map(seed):
    """FREE cells are free; BLOCKED cells are blocked or off the map; nothing is claimed beyond the radius."""
    blocked, obs, goal = random_walk(seed, 80, density=0.3)
    height, width = blocked.shape
    claims = 0
    for o in obs:
        for (dr, dc), state in memory_facts_np(o, SMALL.radius).items():
            r, c = goal[0] + dr, goal[1] + dc
            inside = 0 <= r < height and 0 <= c < width
            if state == M.FREE:
                assert inside and not blocked[r, c]
            else:
                assert not inside or blocked[r, c]
            claims += 1
    assert claims > 0


def test_memory_state_and_features_per_agent():
    big = M.MemoryConfig()
    assert big.bytes_per_agent() == 3 * 32 * 32
    assert sum(a.nbytes for a in M.empty_memory(big)) == big.bytes_per_agent()
    assert big.feature_size() == 3 * 49
    assert M.update_table(big.radius)[0].shape == (1 + 16 * big.radius, 2)
    for bad in (dict(crop=4), dict(grid=6), dict(radius=0), dict(visit_cap=0)):
        with pytest.raises(InputError):
            ModelConfig(kind="memory-lstm", memory=M.MemoryConfig(**bad)).validate()


def _sequences(seed: int, seq_len: int = 40):
    """Random walks joined into one stream (a path start at each walk), cut into sequences."""
    obs, starts = [], []
    for i in range(4):
        _, o, _ = random_walk(seed * 10 + i, 30 + 7 * i)
        obs.append(o)
        starts.append(np.arange(len(o)) == 0)
    obs, starts = np.concatenate(obs), np.concatenate(starts)
    return make_sequences(obs, np.zeros(len(obs), np.int32), starts, seq_len)


def test_training_features_equal_the_rollout_features():
    seqs = _sequences(5)
    feats = np.asarray(jax.jit(functools.partial(M.sequence_features, SMALL))(seqs.obs, seqs.reset))
    for b in range(seqs.obs.shape[0]):
        mem = M.empty_memory(SMALL)
        for t in range(seqs.obs.shape[1]):
            if seqs.reset[b, t]:
                mem = M.empty_memory(SMALL)
            mem, f = _jit_step(SMALL)(mem, jnp.asarray(seqs.obs[b, t]))
            np.testing.assert_array_equal(feats[b, t], np.asarray(f), err_msg=f"sequence {b}, step {t}")


@pytest.mark.parametrize("kind", ["memory-lstm", "memory-gru", "memory-mlp"])
def test_fused_sequence_pass_equals_stepping_the_policy_and_the_numpy_twin(kind):
    cfg = dataclasses.replace(CFG, kind=kind, mlp_hidden=(16,))
    params = jax.tree_util.tree_map(lambda a: a * 3.0, init_params(cfg, jax.random.key(1)))
    seqs = _sequences(6)
    fused = np.asarray(jax.jit(functools.partial(sequence_logits, cfg))(params, seqs.obs, seqs.reset))
    stepped = np.asarray(jax.jit(train.policy_forward(make_policy(cfg)))(params, seqs.obs, seqs.reset))
    np.testing.assert_allclose(fused, stepped, atol=2e-5)
    init_np, apply_np = numpy_policy(cfg, params)
    carry = None
    for t in range(seqs.obs.shape[1]):
        carry = init_np() if seqs.reset[0, t] else carry
        carry, logits = apply_np(carry, seqs.obs[0, t])
        np.testing.assert_allclose(logits, fused[0, t], atol=2e-4)


def test_param_count_grows_by_the_crop_only():
    plain = ModelConfig(kind="lstm", hidden=6, extra_inputs=("goal-sincos",))
    shapes = jax.eval_shape(functools.partial(init_params, CFG), jax.random.key(0))
    assert param_count(shapes) - param_count(jax.eval_shape(functools.partial(init_params, plain),
                                                             jax.random.key(0))) == 4 * 6 * SMALL.feature_size()
    mem, net = init_carry_for(CFG)
    assert isinstance(mem, M.MemoryState) and len(net) == 1


def test_rollout_equals_the_numpy_reference_rollout():
    rng = np.random.default_rng(7)
    maps = [rng.random((14, 17)) < 0.2, rng.random((20, 11)) < 0.25]
    from conftest import random_scenarios

    batch = random_scenarios(maps, 6, rng, accept=lambda length, cells: len(cells) > 3)
    bank = build_bank([GridMap(f"m{i}", b) for i, b in enumerate(maps)])
    params = jax.tree_util.tree_map(lambda a: a * 4.0, init_params(CFG, jax.random.key(2)))
    proto = Protocol.strict(budget_factor=4.0)
    res = rollout(make_policy(CFG), params, bank, batch, proto, record_cells=True)
    init_np, apply_np = numpy_policy(CFG, params)
    episodes = rollout_reference(init_np, apply_np, maps, batch, proto)
    for i, ep in enumerate(episodes):
        assert (bool(res.success[i]), bool(res.timeout[i]), int(res.steps[i])) == (ep.success, ep.timeout, ep.steps)
        np.testing.assert_array_equal(res.cells[i, : ep.steps + 1], np.array(ep.cells), err_msg=f"scenario {i}")
    assert max(ep.steps for ep in episodes) > 10


def test_memory_model_trains_saves_and_loads(tmp_path):
    from jaxnav.training import config as C
    from tests.test_train import synthetic_stream

    base = C.Config(name="mem", models=(CFG,))
    t = dataclasses.replace(base.train, seq_len=32, batch_size=2, epochs=4, optimizer="adam", learning_rate=0.03,
                            checkpoint_every=1)
    cfg = C.validate(dataclasses.replace(base, train=t))
    streams = train.Streams(synthetic_stream(320, 1), synthetic_stream(96, 2))
    out = tmp_path / "mem"
    summary = train.run(cfg, out, streams=streams, progress=False, log=lambda m: None)
    loaded = runs.load_run(out)
    assert C.load_yaml(out / "config.yaml") == cfg and loaded.model_configs[CFG.model_key].memory == SMALL
    lines = loaded.metrics
    assert lines[-1]["train_loss"] < lines[0]["train_loss"]
    params = loaded.agents[CFG.model_key].params
    s = streams.val
    seqs = make_sequences(s.obs, s.action, s.path_start, 32)
    acc = train.loss_accuracy(jax.jit(functools.partial(train.eval_stats, train.model_forward(CFG)))(params, seqs))[1]
    assert acc == pytest.approx(summary["models"][CFG.model_key]["val_accuracy"], abs=1e-9)


def test_aligned_sequences_hold_whole_paths_and_every_step_once():
    rng = np.random.default_rng(8)
    lengths = rng.integers(1, 30, size=40).tolist() + [70]  # one path longer than a sequence
    starts = np.concatenate([np.arange(k) == 0 for k in lengths])
    n = len(starts)
    obs = np.zeros((n, 11), np.float32)
    obs[:, 0] = np.arange(n)  # the step's index, to find it again
    action = (np.arange(n) % 8).astype(np.int32)
    seqs = make_sequences(obs, action, starts, 32, align_paths=True)
    kept = seqs.obs[..., 0][seqs.mask]
    np.testing.assert_array_equal(kept, np.arange(n))  # every step once, in order
    np.testing.assert_array_equal(seqs.action[seqs.mask], action)
    # a path start resets; apart from the long path, no path is cut by a sequence start
    flat_reset, flat_mask = seqs.reset.reshape(-1), seqs.mask.reshape(-1)
    np.testing.assert_array_equal(flat_reset[flat_mask], starts | (np.flatnonzero(flat_mask) % 32 == 0))
    cut = np.flatnonzero(flat_mask & (np.arange(flat_mask.size) % 32 == 0))
    cut_steps = obs[:, 0][np.isin(np.arange(n), (seqs.obs[..., 0].reshape(-1)[cut]).astype(int))].astype(int)
    assert all(starts[i] or i >= n - 70 for i in cut_steps)
    plain = make_sequences(obs, action, starts, 32)
    assert plain.obs.shape[0] < seqs.obs.shape[0]
