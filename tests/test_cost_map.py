"""The field's learned cost map (issue 18, the value-iteration-network-style correction): the cost weights against
the NumPy twin's cell by cell on walks that wrap and forget, the converged costed field against a Dijkstra with the
same costs, zero weights = the free-space field bit for bit, the costed planner's rollout against the NumPy twin's
cell for cell, the traced-weights policy (what the fit evaluates) = the configured one, and the settings' errors."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_window import converged, observations, random_walk, run_window, small_map, state_at

from jaxnav.agents import field as F
from jaxnav.agents import window as W
from jaxnav.errors import ConfigError
from jaxnav.testing.window import NumpyWindow

THETA = (0.3, 0.25, 0.1, -0.05, -0.02)  # a cost map that matters: unknown cells cost more, more beside walls


def test_cost_weights_equal_the_twins_cell_by_cell():
    cfg = W.WindowConfig(size=16, sweeps=2, unknown_cost=THETA)
    blocked = small_map(5, size=36, density=0.25)
    cells, goal = random_walk(blocked, 50, 3, drift=[(1, 0), (0, 1)])
    obs = observations(blocked, cells, goal)
    states = run_window(cfg, obs)[0]
    twin = NumpyWindow(16)
    weights = jax.jit(jax.vmap(lambda s: F.cost_map(cfg, s, jnp.asarray(THETA, jnp.float32))))(states)
    seen = set()
    for t in range(len(cells)):
        twin.update(obs[t])
        got = W.unrolled(state_at(states, t), weights[t])
        want = twin.cost_weights(THETA)
        np.testing.assert_array_equal(got, want, err_msg=f"step {t}")
        seen |= set(np.unique(want).tolist())
    assert len(seen) > 4 and min(seen) >= F.W_MIN and max(seen) <= F.W_MAX  # several feature counts occurred


@pytest.mark.parametrize("border,walk", [("all", 1), ("nearest", 2)])
def test_costed_field_converges_to_the_costed_dijkstra(border, walk):
    cfg = W.WindowConfig(size=16, sweeps=2, border=border, unknown_cost=THETA)
    blocked = small_map(6, size=36, density=0.2)
    cells, goal = random_walk(blocked, 48, walk, drift=[(1, 0), (0, 1)])
    obs = observations(blocked, cells, goal)
    states = run_window(cfg, obs)[0]
    ts = list(range(0, 48, 8))
    done = converged(cfg, states, ts)
    twin = NumpyWindow(16)
    free = NumpyWindow(16)
    differs = 0
    for t in range(len(cells)):
        twin.update(obs[t])
        free.update(obs[t])
        if t not in ts:
            continue
        s = state_at(done, ts.index(t))
        got = W.unrolled(s, s.field).astype(np.float64)
        want = twin.field(border, THETA)
        np.testing.assert_array_equal(np.isinf(got), np.isinf(want), err_msg=f"reachability, step {t}")
        fin = np.isfinite(want)
        np.testing.assert_allclose(got[fin], want[fin], rtol=1e-5, atol=1e-4, err_msg=f"field, step {t}")
        differs += int(np.sum(np.abs(want[fin] - free.field(border)[fin]) > 0.5))
    assert differs > 0  # the costs changed the distances


def test_zero_weights_are_the_free_space_field_bit_for_bit():
    plain = W.WindowConfig(size=16, sweeps=3)
    costed = dataclasses.replace(plain, unknown_cost=(0.0,) * len(W.COST_FEATURES))
    blocked = small_map(8, size=30, density=0.2)
    cells, goal = random_walk(blocked, 30, 5)
    obs = observations(blocked, cells, goal)
    a, b = run_window(plain, obs)[0], run_window(costed, obs)[0]
    # the bound differs (W_MAX x the span) but no finite distance reaches either bound on this window
    np.testing.assert_array_equal(np.asarray(a.field), np.asarray(b.field))


def _scenarios():
    from conftest import random_scenarios

    from jaxnav.maps.mapio import GridMap
    from jaxnav.sim.bank import build_bank

    rng = np.random.default_rng(5)
    maps = [small_map(21, size=26, density=0.22), small_map(22, size=24, density=0.3)]
    batch = random_scenarios(maps, 4, rng, accept=lambda length, cells: length > 8)
    return maps, batch, build_bank([GridMap(f"w{m}", b) for m, b in enumerate(maps)])


def test_costed_planner_rollout_equals_the_numpy_twin_cell_for_cell():
    from jaxnav.sim.rollout import rollout
    from jaxnav.sim.rules import Protocol
    from jaxnav.testing.rollout import rollout_reference
    from jaxnav.testing.window import NumpyFieldPlanner

    cfg = W.WindowConfig(size=16, sweeps=2, unknown_cost=THETA)
    maps, batch, bank = _scenarios()
    protocol = Protocol.strict()
    res = rollout(F.field_policy(cfg), {}, bank, batch, protocol, record_cells=True)
    init_np, apply_np = NumpyFieldPlanner.as_policy(cfg.size, cfg.sweeps, cfg.border, cfg.unknown_cost)
    episodes = rollout_reference(init_np, apply_np, maps, batch, protocol)
    for i, ep in enumerate(episodes):
        assert (bool(res.success[i]), bool(res.timeout[i]), int(res.steps[i])) == (ep.success, ep.timeout, ep.steps), i
        np.testing.assert_array_equal(res.cells[i, : ep.steps + 1], np.array(ep.cells), err_msg=f"scenario {i}")
    # the traced weights (the fit's policy) walk the same cells as the configured ones
    fit = rollout(F.costed_field_policy(dataclasses.replace(cfg, unknown_cost=())), jnp.asarray(THETA, jnp.float32),
                  bank, batch, protocol, record_cells=True)
    np.testing.assert_array_equal(np.asarray(fit.cells), np.asarray(res.cells))
    plain = rollout(F.field_policy(dataclasses.replace(cfg, unknown_cost=())), {}, bank, batch, protocol,
                    record_cells=True)
    assert not np.array_equal(np.asarray(plain.cells), np.asarray(res.cells))  # the cost map changed some walk
    assert F.field_policy(cfg).name == "window-field-m16-k2-costed"


@pytest.mark.parametrize("value", [(1.0,), (0.0, 0.0, 0.0, float("nan"), 0.0), (0, 0, 0, 0, "a"), [0.0] * 5,
                                   (True, 0, 0, 0, 0)])
def test_bad_cost_weights_are_one_line_errors(value):
    cfg = dataclasses.replace(W.WindowConfig(), unknown_cost=value)
    with pytest.raises(ConfigError, match="window.unknown_cost") as err:
        cfg.validate()
    assert "\n" not in str(err.value)


def test_the_evaluation_names_a_runs_costed_window_and_refuses_others():
    from types import SimpleNamespace

    from jaxnav.agents.config import ModelConfig
    from jaxnav.evaluation.experiments import run_windows, select_agents
    from jaxnav.training.config import Config, DaggerConfig

    costed = W.WindowConfig(size=16, sweeps=2, unknown_cost=THETA)
    model = ModelConfig(kind="planner-lstm", hidden=4, window=costed)
    run = SimpleNamespace(config=Config(models=(model,), dagger=DaggerConfig(rounds=1, teacher="window",
                                                                             window=costed)))
    windows = run_windows(run)
    assert list(windows) == ["window-field-m16-k2-costed"]
    agents = select_agents({}, ["window-field-m16-k2-costed", "window-field-m16-k2"], windows)
    assert agents["window-field-m16-k2-costed"].policy.name == "window-field-m16-k2-costed"
    assert agents["window-field-m16-k2"].policy.name == "window-field-m16-k2"  # the free-space one stays generic
    with pytest.raises(ConfigError, match="window-field-m32-k2-costed") as err:
        select_agents({}, ["window-field-m32-k2-costed"], windows)
    assert "\n" not in str(err.value)
    plain = SimpleNamespace(config=Config(models=(ModelConfig(kind="lstm"),)))
    assert run_windows(plain) == {}
