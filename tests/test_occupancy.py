"""Occupancy anticipation (issue 26): the network's inputs and targets against slow twins (map order against the
window's own unrolling, the 3 x 3 features against the cost map's, the truth against a NumPy crop, the windows
replayed along a walk against the planner's own windows), the network against its NumPy twin on random windows,
the calibration scores against their formulas, a tiny
training run that learns, resumes bitwise and is reported by ``python -m jaxnav.evaluate``, and bad settings."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import untrained_lstm_run
from test_window import observations, random_walk, run_window, state_at

from jaxnav.agents import field as F
from jaxnav.agents import occupancy as occ
from jaxnav.agents import window as W
from jaxnav.errors import ConfigError, JaxnavError
from jaxnav.maps.mapio import GridMap
from jaxnav.sim.bank import ScenarioBatch, build_bank
from jaxnav.training import config as C
from jaxnav.training import occupancy as T


def _map(seed: int, size: int = 40, density: float = 0.25) -> np.ndarray:
    blocked = np.random.default_rng(seed).random((size, size + 3)) < density
    blocked[0], blocked[-1], blocked[:, 0], blocked[:, -1] = True, True, True, True
    return blocked


def _walk(seed: int, steps: int = 60):
    blocked = _map(seed)
    cells, goal = random_walk(blocked, steps, seed, drift=[(1, 1), (-1, 0)])
    return blocked, cells, goal


CFG = W.WindowConfig(size=16, sweeps=1)


def test_map_order_and_features_equal_the_windows_own_views():
    blocked, cells, goal = _walk(3)
    states = run_window(CFG, observations(blocked, cells, goal))[0]
    for t in (0, 7, 30, 59):
        s = state_at(states, t)
        mo = np.asarray(occ.map_order(s))
        np.testing.assert_array_equal(mo, W.unrolled(s))
        want = np.stack([W.unrolled(s, np.asarray(f)) for f in F.cost_features(CFG, s)], axis=-1)
        np.testing.assert_array_equal(np.asarray(occ.cost_feature_stack(CFG, s)), want)
        np.testing.assert_array_equal(np.asarray(occ.map_features(jnp.asarray(mo))), want)
    assert (mo == W.UNKNOWN).any() and (mo == W.BLOCKED).any() and (mo == W.FREE).any()


def test_truth_is_the_map_cropped_around_the_agent():
    blocked = _map(4, size=20)
    bank = build_bank([GridMap("m", blocked)])
    m = 16
    for pos in ((1, 1), (10, 12), (18, 21)):
        got = np.asarray(occ.truth(bank, jnp.int32(0), jnp.asarray(pos, jnp.int32), m))
        want = np.ones((m, m), bool)  # off the map: blocked
        for i in range(m):
            for j in range(m):
                r, c = pos[0] + i - m // 2, pos[1] + j - m // 2
                if 0 <= r < blocked.shape[0] and 0 <= c < blocked.shape[1]:
                    want[i, j] = blocked[r, c]
        np.testing.assert_array_equal(got, want)


def test_windows_along_a_walk_are_the_planners_own_windows():
    """Replaying a recorded walk through the window's sensing gives the window the planner had at each step (the
    cell states depend on the observations only), and the truth at the agent's cell of that step."""
    walks = [_walk(5, 50), _walk(6, 50)]
    bank = build_bank([GridMap(f"m{i}", b) for i, (b, _, _) in enumerate(walks)])
    cells = np.stack([c for _, c, _ in walks]).astype(np.int32)
    batch = ScenarioBatch(map_index=jnp.arange(2, dtype=jnp.int32), start=jnp.asarray(cells[:, 0]),
                          goal=jnp.asarray(np.stack([g for _, _, g in walks])), optimal=jnp.zeros(2),
                          astar_steps=jnp.zeros(2, jnp.int32))
    picks = np.array([[0, 17, 49], [49, 3, 25]], np.int32)
    got_cells, got_truth = T.windows_along(CFG, bank, batch, cells, picks)
    for i, (blocked, walk, goal) in enumerate(walks):
        states = run_window(CFG, observations(blocked, walk, goal))[0]
        for s, t in enumerate(picks[i]):
            np.testing.assert_array_equal(np.asarray(got_cells[i, s]), W.unrolled(state_at(states, int(t))))
            want = np.asarray(occ.truth(bank, jnp.int32(i), jnp.asarray(walk[t]), CFG.size))
            np.testing.assert_array_equal(np.asarray(got_truth[i, s]), want)


def test_calibration_scores_are_their_formulas():
    p = np.array([0.9, 0.2, 0.5, 0.05, 0.7])
    y = np.array([True, False, True, False, False])
    mask = np.array([True, True, True, True, False])
    got = T.calibration(p, y, mask)
    pm, ym = p[:4], y[:4].astype(float)
    assert got["cells"] == 4 and got["blocked_share"] == 0.5
    assert np.isclose(got["log_loss"], -np.mean(ym * np.log(pm) + (1 - ym) * np.log(1 - pm)))
    assert np.isclose(got["brier"], np.mean((pm - ym) ** 2))
    # bins of width 0.1: 0.9 -> bin 9 (gap 0.1), 0.2 -> 2 (0.2), 0.5 -> 5 (0.5), 0.05 -> 0 (0.05)
    assert np.isclose(got["ece"], (0.1 + 0.2 + 0.5 + 0.05) / 4)
    assert T.calibration(p, y, np.zeros(5, bool))["log_loss"] is None


TINY = {"algo": "occupancy", "name": "occupancy-tiny", "window": {"size": 16, "sweeps": 2},
        "occupancy": {"channels": 4, "dilations": [1, 2]}, "problems": 16, "samples_per_walk": 2, "updates": 30,
        "batch": 8, "log_every": 10, "learning_rate": 0.01, "prices": [1.0]}


@pytest.mark.slow
def test_a_tiny_run_learns_resumes_bitwise_and_is_reported(tmp_path, movingai):
    cfg = C.resolve_occupancy(TINY)
    whole = T.run(cfg, tmp_path / "whole", quiet=True, log=lambda m: None)
    lines = [json.loads(x) for x in (tmp_path / "whole" / "metrics.jsonl").read_text().splitlines()]
    assert [x["updates"] for x in lines] == [10, 20, 30]
    assert lines[-1]["train_loss"] < lines[0]["train_loss"]
    assert whole["weights"] == occ.num_weights(occ.make_net(cfg.occupancy).init(
        jax.random.key(0), jnp.zeros((1, 16, 16), jnp.uint8)))
    # stopped after its first unit, then resumed: the same weights bit for bit
    T.run(C.resolve_occupancy({**TINY, "max_seconds": 0}), tmp_path / "cut", quiet=True, log=lambda m: None)
    T.run(cfg, tmp_path / "cut", resume=True, quiet=True, log=lambda m: None)
    for a, b in zip(T.model_files(tmp_path / "whole"), T.model_files(tmp_path / "cut")):
        assert a.read_bytes() == b.read_bytes()
    from jaxnav.evaluate import main as evaluate

    maze = sorted((movingai / "maze").glob("maze512-2-*.map.scen"))[:1]
    assert evaluate(["--run", str(tmp_path / "whole"), "--maps", *map(str, maze), "--paths-per-map", "3",
                     "--max-length", "60", "--no-plots"]) == 0
    report = json.loads((tmp_path / "whole" / "calibration.json").read_text())
    fam = report["families"]["maze-2"]
    assert set(fam) >= {"occupancy-net", "cost-features", "fill-rate", "family-fill-rate"}
    assert fam["occupancy-net"]["cells"] > 0 and "maze-2" in (tmp_path / "whole" / "calibration.md").read_text()
    # the priced planner as an agent of a grid run's tables (--prior): the calibration's own figure on the same
    # problems (both sample them the same way), and a grid run is refused as the prior
    grid = untrained_lstm_run(tmp_path / "grid", "grid")
    argv = ["--run", str(grid), "--maps", *map(str, maze), "--paths-per-map", "3", "--max-length", "60",
            "--no-plots", "--time-paths", "0", "--prior", str(tmp_path / "whole"), "--agents", "occupancy-x1"]
    assert evaluate(argv) == 0
    row = json.loads((grid / "results.json").read_text())["protocols"]["strict"]["families"]["maze-2"]["agents"]
    assert row["occupancy-x1"]["success_rate"] == pytest.approx(fam["success"]["occupancy x1"]["success"])
    with pytest.raises(JaxnavError, match=r"grid: not an occupancy run \(algo: occupancy\); --prior takes one$"):
        evaluate_main_raising(argv[:-4] + ["--prior", str(grid)])


def evaluate_main_raising(argv):
    """``python -m jaxnav.evaluate``'s body without the one-line-error wrapper (the error itself is checked)."""
    from jaxnav.evaluate import main

    return main.__wrapped__(argv)


@pytest.mark.parametrize("key, value, words", [
    ("occupancy.channels", "0", "occupancy.channels must be an integer in 1..256, got 0"),
    ("occupancy.dilations", "[1, 0]", "occupancy.dilations must be 1 to 8 integers in 1..64"),
    ("samples_per_walk", "0", "samples_per_walk = 0: must be in 1..64"),
    ("val_fraction", "1.0", "val_fraction = 1.0: must be in (0, 1)"),
    ("window.size", "24", "window"),
])
def test_bad_settings_are_one_line_errors_naming_the_key(key, value, words):
    with pytest.raises(ConfigError) as err:
        C.resolve_occupancy(TINY, [f"{key}={value}"])
    assert words in str(err.value) and "\n" not in str(err.value)


def test_the_prior_prices_unknown_cells_and_with_no_belief_is_the_free_space_planner():
    """``prior_weight`` is ``1 + price * p`` on the unknown cells (map order put back in the ring), 1 elsewhere; a
    network sure that nothing is blocked gives the free-space planner's walks cell for cell."""
    from conftest import random_scenarios

    from jaxnav.sim.rollout import rollout
    from jaxnav.sim.rules import Protocol

    cfg = occ.OccupancyConfig(channels=3, dilations=(1, 2))
    net = occ.make_net(cfg)
    params = net.init(jax.random.key(1), jnp.zeros((1, 16, 16), jnp.uint8))
    blocked, cells, goal = _walk(7, 40)
    s = state_at(run_window(CFG, observations(blocked, cells, goal))[0], 39)
    x = jnp.arange(256, dtype=jnp.int32).reshape(16, 16)
    np.testing.assert_array_equal(np.asarray(occ.ring_order(s, occ.map_order(s, x))), np.asarray(x))
    w = W.unrolled(s, np.asarray(occ.prior_weight(net, params, s, 2.0)))
    p = np.asarray(jax.nn.sigmoid(net.apply(params, jnp.asarray(W.unrolled(s)))))
    unknown = W.unrolled(s) == W.UNKNOWN
    np.testing.assert_allclose(w[unknown], 1 + 2.0 * p[unknown], rtol=1e-6)
    assert np.all(w[~unknown] == 1.0)
    sure = jax.tree_util.tree_map(jnp.zeros_like, params)
    sure["params"]["Conv_2"]["bias"] = jnp.full((1,), -1e4)  # p = 0 everywhere
    maps = [_map(8, size=30), _map(9, size=26)]
    batch = random_scenarios(maps, 4, np.random.default_rng(2), accept=lambda length, c: length > 8)
    bank = build_bank([GridMap(f"m{i}", b) for i, b in enumerate(maps)])
    a = rollout(occ.prior_field_policy(CFG, cfg, 2.0), sure, bank, batch, Protocol.strict(), record_cells=True)
    b = rollout(F.field_policy(CFG), {}, bank, batch, Protocol.strict(), record_cells=True)
    np.testing.assert_array_equal(np.asarray(a.cells), np.asarray(b.cells))
    assert np.asarray(b.success).any()


def test_the_networks_predictions_equal_the_numpy_twin_on_random_windows():
    from jaxnav.testing.occupancy import numpy_occupancy

    cfg = occ.OccupancyConfig(channels=5, dilations=(1, 3, 2))
    net = occ.make_net(cfg)
    params = net.init(jax.random.key(3), jnp.zeros((1, 16, 16), jnp.uint8))
    cells = np.random.default_rng(4).integers(0, 3, (6, 16, 16)).astype(np.uint8)
    got = np.asarray(net.apply(params, jnp.asarray(cells)))
    for i in range(len(cells)):
        np.testing.assert_allclose(got[i], numpy_occupancy(params, cells[i], cfg.dilations), rtol=1e-5, atol=1e-5)
    assert np.std(got) > 1e-3  # the logits vary over the windows: the comparison is not of constants
