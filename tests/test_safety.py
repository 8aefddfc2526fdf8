"""An agent that owns its safety (issue 26): the moves its own eight ranges prove illegal are masked in the logits it
acts on (``jaxnav.sim.policy.safe``, ``ModelConfig.safe_moves``), so under the paper's rules (plain argmax, a
collision ends the episode) it never walks into a wall it sees, and under the strict rules nothing changes.

Random walks that prefer walls, under both rule sets; a planner agent with the flag against its NumPy twin cell for
cell under the paper's rules; the same agent without the flag collides (so the check can fail); bad values are
one-line errors naming the key."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.agents.config import ModelConfig
from jaxnav.agents.networks import init_params, make_policy
from jaxnav.agents.window import WindowConfig
from jaxnav.errors import ConfigError
from jaxnav.maps.mapio import GridMap
from jaxnav.moves import DCOL, DROW, move_legal
from jaxnav.sim.bank import build_bank
from jaxnav.sim.policy import Policy, safe
from jaxnav.sim.rollout import rollout
from jaxnav.sim.rules import Protocol, mask_own_moves
from jaxnav.testing.networks import numpy_policy
from jaxnav.testing.rollout import rollout_reference
from jaxnav.training import config as C

RULES = {"strict": Protocol.strict(), "paper": Protocol.paper(), "paper-masked": Protocol.paper("masked")}


def _maps(seed: int):
    rng = np.random.default_rng(seed)
    return [rng.random((20, 22)) < 0.3, rng.random((18, 18)) < 0.35]


def _scenarios(maps, per_map: int, seed: int):
    from conftest import random_scenarios

    return random_scenarios(maps, per_map, np.random.default_rng(seed), accept=lambda length, cells: length > 4)


def _wall_seeker():
    """A memoryless random walk that prefers the moves its ranges show blocked: without safety it collides at once."""

    def apply(params, carry, obs, key):
        blocked = (obs[:8] <= 0).astype(jnp.float32)
        return carry, 3.0 * blocked + jax.random.normal(key, (8,))

    return Policy("wall-seeker", lambda: (), apply)


def _moves_taken(cells: np.ndarray, steps: int):
    """``[(row, col, move)]``: each move of a recorded walk that changed the cell."""
    out = []
    for t in range(steps):
        (r0, c0), (r1, c1) = cells[t], cells[t + 1]
        if (r0, c0) != (r1, c1):
            k = [k for k in range(8) if (int(DROW[k]), int(DCOL[k])) == (r1 - r0, c1 - c0)]
            out.append((int(r0), int(c0), k[0]))
    return out


@pytest.mark.parametrize("rules", sorted(RULES))
def test_a_safe_walk_never_takes_a_move_its_ranges_show_illegal(rules):
    """Random walks that seek walls: with ``safe`` no collision and every move legal without corner cutting (the
    strictest reading of what the ranges prove), under each rule set; without it the paper's rules end them in a wall."""
    protocol = dataclasses.replace(RULES[rules], budget_steps=60, budget_factor=None)
    maps = _maps(5)
    batch = _scenarios(maps, 6, 5)
    bank = build_bank([GridMap(f"m{i}", b) for i, b in enumerate(maps)])
    walker = _wall_seeker()
    guarded = rollout(safe(walker), {}, bank, batch, protocol, record_cells=True, key=jax.random.key(3))
    assert not np.asarray(guarded.collision).any()
    assert int(np.asarray(guarded.steps).sum()) > 100  # the walks are long enough to meet walls often
    for i in range(len(batch)):
        blocked = maps[int(batch.map_index[i])]
        for r, c, k in _moves_taken(np.asarray(guarded.cells[i]), int(guarded.steps[i])):
            assert move_legal(blocked, r, c, k, False), (rules, i, r, c, k)
    bare = rollout(walker, {}, bank, batch, protocol, record_cells=True, key=jax.random.key(3))
    if protocol.move_rule == "argmax":
        assert np.asarray(bare.collision).mean() > 0.5
    if rules == "strict":  # the agent's mask is the simulator's: the same walk cell for cell
        np.testing.assert_array_equal(np.asarray(bare.cells), np.asarray(guarded.cells))


CFG = ModelConfig(kind="planner-lstm", hidden=5, window=WindowConfig(size=16, sweeps=2), field_prior=0.5)


@pytest.mark.slow
def test_a_safe_planner_agent_under_the_papers_rules_equals_its_numpy_twin_and_never_collides():
    maps = _maps(8)
    batch = _scenarios(maps, 4, 8)
    bank = build_bank([GridMap(f"m{i}", b) for i, b in enumerate(maps)])
    cfg = dataclasses.replace(CFG, safe_moves=True)
    params = jax.tree_util.tree_map(lambda a: a * 4.0, init_params(cfg, jax.random.key(4)))
    proto = Protocol.paper()
    res = rollout(make_policy(cfg), params, bank, batch, proto, record_cells=True)
    init_np, apply_np = numpy_policy(cfg, params)
    episodes = rollout_reference(init_np, apply_np, maps, batch, proto)
    for i, ep in enumerate(episodes):
        assert (bool(res.success[i]), bool(res.collision[i]), int(res.steps[i])) == (ep.success, ep.collision,
                                                                                     ep.steps)
        np.testing.assert_array_equal(res.cells[i, : ep.steps + 1], np.array(ep.cells), err_msg=f"scenario {i}")
    assert not np.asarray(res.collision).any()
    unsafe = rollout(make_policy(CFG), params, bank, batch, proto)  # the same weights, no safety: walls
    assert np.asarray(unsafe.collision).any()
    strict = Protocol.strict()  # under the strict rules the flag changes no move
    a = rollout(make_policy(cfg), params, bank, batch, strict, record_cells=True)
    b = rollout(make_policy(CFG), params, bank, batch, strict, record_cells=True)
    np.testing.assert_array_equal(np.asarray(a.cells), np.asarray(b.cells))


def test_the_masked_loss_and_the_agents_safety_are_one_rule():
    obs = jnp.asarray(np.r_[[0.0, 1.0, 0.0, 2.5, 0.0, 0.0, 1.4, 0.0], [0.3, 7.0, 2.0]], jnp.float32)
    logits = jnp.arange(8, dtype=jnp.float32)
    guarded = safe(Policy("id", lambda: (), lambda p, c, o, k: (c, logits)))
    _, acted = guarded.apply({}, (), obs, jax.random.key(0))
    assert guarded.name == "id-safe"
    np.testing.assert_array_equal(np.asarray(acted), np.asarray(mask_own_moves(logits, obs)))
    assert int(jnp.argmax(acted)) == 6  # the most probable move its ranges allow
    # no move allowed at all (an enclosed cell): the logits are kept, the agent stays where it is
    enclosed = obs.at[:8].set(0.0)
    np.testing.assert_array_equal(np.asarray(mask_own_moves(logits, enclosed)), np.asarray(logits))


@pytest.mark.parametrize("value", ["no", 1, None])
def test_bad_safe_moves_is_a_one_line_error_naming_the_key(value):
    with pytest.raises(ConfigError) as err:
        C.from_dict({"models": [{"kind": "planner-lstm", "name": "p", "safe_moves": value}]})
    assert "safe_moves" in str(err.value) and "models.0" in str(err.value) and "\n" not in str(err.value)


def test_the_window_planner_under_the_papers_rules_equals_its_numpy_twin_and_never_collides():
    """The free-space planner on the window (``window-field-*``, the device teacher) under plain argmax: before its
    field reaches the agent (one sweep a step, goals far across the window) it takes the lowest move its window does
    not know illegal, never a wall; through the batched rollout = NumpyFieldPlanner cell for cell."""
    from jaxnav.agents.field import field_policy
    from jaxnav.testing.window import NumpyFieldPlanner

    cfg = WindowConfig(size=16, sweeps=1)
    maps = _maps(11)
    batch = _scenarios(maps, 6, 11)
    bank = build_bank([GridMap(f"m{i}", b) for i, b in enumerate(maps)])
    proto = Protocol.paper()
    res = rollout(field_policy(cfg), {}, bank, batch, proto, record_cells=True)
    init_np, apply_np = NumpyFieldPlanner.as_policy(cfg.size, cfg.sweeps, cfg.border)
    episodes = rollout_reference(init_np, apply_np, maps, batch, proto)
    for i, ep in enumerate(episodes):
        assert (bool(res.success[i]), bool(res.collision[i]), int(res.steps[i])) == (ep.success, ep.collision,
                                                                                     ep.steps), i
        np.testing.assert_array_equal(res.cells[i, : ep.steps + 1], np.array(ep.cells), err_msg=f"scenario {i}")
    assert not np.asarray(res.collision).any()
    assert np.asarray(res.success).mean() > 0.5
