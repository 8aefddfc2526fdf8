"""The planner agent (issue 18): a network fed the field's relative neighbour distances from the knowledge window in
its carry. The sequence pass against stepping the policy and the NumPy twin, the rollout against the NumPy reference
rollout cell for cell, the prior (an untrained agent with a large gain is the free-space planner), weights and errors."""

from __future__ import annotations

import dataclasses
import functools

import jax
import numpy as np
import pytest

from jaxnav.agents import field as F
from jaxnav.agents.coarse import CoarseConfig
from jaxnav.agents.config import ModelConfig
from jaxnav.agents.networks import init_carry_for, init_params, make_policy, param_count, sequence_logits
from jaxnav.agents.window import WindowConfig, WindowState
from jaxnav.errors import ConfigError
from jaxnav.maps.mapio import GridMap
from jaxnav.sim.bank import build_bank
from jaxnav.sim.rollout import rollout
from jaxnav.sim.rules import Protocol
from jaxnav.testing.networks import numpy_policy
from jaxnav.testing.rollout import rollout_reference
from jaxnav.training import config as C
from jaxnav.training import trainer as train

SMALL = WindowConfig(size=16, sweeps=2)  # smaller than the maps below: the window forgets
CFG = ModelConfig(kind="planner-lstm", hidden=5, window=SMALL, field_prior=2.0)


def _maps(seed: int):
    rng = np.random.default_rng(seed)
    return [rng.random((24, 26)) < 0.22, rng.random((22, 20)) < 0.28]


def _scenarios(maps, per_map: int, seed: int):
    from conftest import random_scenarios

    return random_scenarios(maps, per_map, np.random.default_rng(seed), accept=lambda length, cells: length > 6)


def _sequences(seed: int, length: int = 40):
    """Observations of random-policy walks with path starts, as the trainer's sequences (reset mid-sequence)."""
    maps = _maps(seed)
    batch = _scenarios(maps, 2, seed)
    bank = build_bank([GridMap(f"m{i}", b) for i, b in enumerate(maps)])
    from jaxnav.sim.policy import Policy

    wander = Policy("wander", lambda: (), lambda p, c, o, k: (c, jax.random.normal(k, (8,))))
    res = rollout(wander, {}, bank, batch, Protocol.strict(), max_steps=length, record_cells=True,
                  key=jax.random.key(seed))
    from jaxnav.training.dagger import label_walks, walks

    cells = walks(res.cells, res.steps, batch.goal)
    from jaxnav.sim.problems import Problems

    problems = Problems(family="t", map_paths=("", ""), map_names=("m0", "m1"), map_index=batch.map_index,
                        start=batch.start, goal=batch.goal, optimal=batch.optimal.astype(np.float64),
                        line=np.zeros(len(batch.goal), np.int32), astar_steps=batch.astar_steps)
    pairs = [(GridMap(f"m{i}", b), None) for i, b in enumerate(maps)]
    steps = label_walks("field", pairs, problems, cells, {})
    return train.make_sequences(steps.obs, steps.action, steps.path_start, 32)


@pytest.mark.parametrize("kind", ["planner-lstm", "planner-gru"])
def test_fused_sequence_pass_equals_stepping_the_policy_and_the_numpy_twin(kind):
    cfg = dataclasses.replace(CFG, kind=kind, mlp_hidden=(12,))
    params = jax.tree_util.tree_map(lambda a: a * 3.0, init_params(cfg, jax.random.key(1)))
    seqs = _sequences(3)
    assert np.asarray(seqs.reset)[:, 1:].any()  # a path starts mid-sequence: the window is emptied there
    fused = np.asarray(jax.jit(functools.partial(sequence_logits, cfg))(params, seqs.obs, seqs.reset))
    stepped = np.asarray(jax.jit(train.policy_forward(make_policy(cfg)))(params, seqs.obs, seqs.reset))
    np.testing.assert_allclose(fused, stepped, atol=2e-5)
    featured = train.with_features(cfg, seqs)  # the trainer computes the features once, then the epochs read them
    assert featured.obs.shape[-1] == 19
    np.testing.assert_array_equal(
        np.asarray(jax.jit(functools.partial(sequence_logits, cfg))(params, featured.obs, seqs.reset)), fused)
    init_np, apply_np = numpy_policy(cfg, params)
    for b in range(2):
        carry = None
        for t in range(seqs.obs.shape[1]):
            carry = init_np() if seqs.reset[b, t] or carry is None else carry
            carry, logits = apply_np(carry, np.asarray(seqs.obs[b, t]))
            np.testing.assert_allclose(logits, fused[b, t], atol=2e-4, err_msg=f"sequence {b}, step {t}")


COSTED = dataclasses.replace(CFG, window=dataclasses.replace(SMALL, unknown_cost=(0.3, 0.25, 0.1, -0.05, -0.02)))


TWO_LEVEL = dataclasses.replace(CFG, window=dataclasses.replace(
    SMALL, coarse=CoarseConfig(size=8, block=4, sweeps=1, wall_cost=3.0)))


@pytest.mark.parametrize("cfg", [CFG, COSTED, TWO_LEVEL], ids=["free-space", "costed", "two-level"])
def test_rollout_equals_the_numpy_reference_rollout_cell_for_cell(cfg):
    """The planner agent (its window's field free-space, priced by a learned cost map, or over a coarse level of
    blocks) through the batched rollout = the NumPy reference agent one step at a time, cell for cell."""
    maps = _maps(11)
    batch = _scenarios(maps, 3, 11)
    bank = build_bank([GridMap(f"m{i}", b) for i, b in enumerate(maps)])
    params = jax.tree_util.tree_map(lambda a: a * 3.0, init_params(cfg, jax.random.key(2)))
    proto = Protocol.strict()
    res = rollout(make_policy(cfg), params, bank, batch, proto, record_cells=True)
    init_np, apply_np = numpy_policy(cfg, params)
    episodes = rollout_reference(init_np, apply_np, maps, batch, proto)
    for i, ep in enumerate(episodes):
        assert (bool(res.success[i]), bool(res.timeout[i]), int(res.steps[i])) == (ep.success, ep.timeout, ep.steps)
        np.testing.assert_array_equal(res.cells[i, : ep.steps + 1], np.array(ep.cells), err_msg=f"scenario {i}")
    assert max(ep.steps for ep in episodes) > SMALL.size // 2


def test_with_a_large_prior_an_untrained_agent_takes_the_free_space_planners_moves():
    """gain 1e4 drowns the network's own logits: every move of the agent's walk is one of the field's best moves
    (the network only breaks the field's ties), and it reaches goals as field_policy does."""
    from jaxnav.agents.field import TIE
    from jaxnav.moves import move_of_delta

    cfg = dataclasses.replace(CFG, field_prior=1e4, field_scale=8.0)
    maps = _maps(5)
    batch = _scenarios(maps, 3, 5)
    params = init_params(cfg, jax.random.key(0))
    init_np, apply_np = numpy_policy(cfg, params)
    seen = []

    def recording(carry, obs):
        carry, logits = apply_np(carry, obs)
        seen.append(carry[0].neighbour_distances())
        return carry, logits

    episodes = rollout_reference(init_np, recording, maps, batch, Protocol.strict())
    t = 0
    for ep in episodes:
        cells = np.array(ep.cells)
        for move in move_of_delta(*np.diff(cells, axis=0).T):
            near = seen[t]
            assert near[move] <= near.min() + 2 * TIE, (t, near, move)
            t += 1
    bank = build_bank([GridMap(f"m{i}", b) for i, b in enumerate(maps)])
    agent = rollout(make_policy(cfg), params, bank, batch, Protocol.strict())
    planner = rollout(F.field_policy(SMALL), {}, bank, batch, Protocol.strict())
    assert agent.success.sum() >= planner.success.sum() - 1 and agent.success.any()


def test_paper_size_weights_and_state():
    """LSTM-12 on 11 + 8 inputs is exactly issue 18's 1,640 weights; the prior adds one; the carry is the window and
    the network's (c, h); a 32-cell window is 4,488 bytes."""
    plain = ModelConfig(kind="planner-lstm", hidden=12, window=WindowConfig(size=32, sweeps=4))
    assert param_count(jax.eval_shape(functools.partial(init_params, plain), jax.random.key(0))) == 1640
    prior = dataclasses.replace(plain, hidden=11, field_prior=4.0)
    assert param_count(jax.eval_shape(functools.partial(init_params, prior), jax.random.key(0))) == 1461
    window, net = init_carry_for(plain)
    assert isinstance(window, WindowState) and len(net) == 1
    assert plain.window.bytes_per_agent() == 4488


@pytest.mark.parametrize("key, value, needle", [
    ("window.size", 48, "window.size"), ("window.sweeps", 0, "window.sweeps"), ("window.border", "edge", "window.border"),
    ("field_scale", 0.0, "field_scale"), ("field_prior", -1.0, "field_prior")])
def test_bad_planner_settings_are_one_line_errors_naming_the_key(key, value, needle):
    models = [{"kind": "planner-lstm", "name": "p", "window": {"size": 32}}]
    if key.startswith("window."):
        models[0]["window"][key.split(".")[1]] = value
    else:
        models[0][key] = value
    with pytest.raises(ConfigError) as err:
        C.from_dict({"models": models})
    assert needle in str(err.value) and "models.0" in str(err.value) and "\n" not in str(err.value)
