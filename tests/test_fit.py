"""Fitting the field's cost map (``algo: field-fit``): the fitness and the antithetic gradient by hand, a tiny fit
through the command that moves the weights, resume bitwise, and its errors."""

from __future__ import annotations

import json

import numpy as np
from conftest import rewound_copy, write_split_plan_maps

from jaxnav.agents.window import COST_FEATURES
from jaxnav.training import config as C
from jaxnav.training import fit


def test_fitness_is_the_mean_share_solved_within_each_budget():
    success = np.array([True, True, False, True])
    steps = np.array([3, 4, 2, 8])
    astar = np.array([2, 2, 2, 4])
    # 1.5x: budgets 3, 3, 3, 6 -> only problem 0; 2x: 4, 4, 4, 8 -> problems 0, 1 and 3 (2 failed)
    assert fit.fitness(success, steps, astar, (1.5,)) == 0.25
    assert fit.fitness(success, steps, astar, (2.0,)) == 0.75
    assert fit.fitness(success, steps, astar, (1.5, 2.0)) == 0.5


def test_antithetic_gradient_recovers_a_linear_slope():
    rng = np.random.default_rng(0)
    slope = np.array([0.5, -1.0, 0.0, 2.0, 0.25], np.float32)
    theta = np.array([0.1, 0.2, -0.3, 0.0, 1.0], np.float32)
    eps = rng.standard_normal((4000, 5)).astype(np.float32)
    cands = fit.candidates(theta, eps, 0.1)
    assert cands.shape == (8001, 5) and np.array_equal(cands[-1], theta)
    scores = cands @ slope + 3.0
    np.testing.assert_allclose(fit.gradient(scores, eps, 0.1), slope, atol=0.08)


def _maps(tmp_path):
    return write_split_plan_maps(tmp_path / "maps", size=28, paths=4, max_bucket=8)


def _cfg(maps, **changes):
    data = {"maps": str(maps), "max_path_length": 40}
    return C.resolve_fit({"algo": "field-fit", "name": "t", "data": data, "window": {"size": 16, "sweeps": 2},
                          "generations": 3, "pairs": 2, "problems": 24, "sigma": 0.3, "learning_rate": 0.2,
                          **changes})


def test_a_tiny_fit_moves_the_weights_and_resumes_bitwise(tmp_path, capsys):
    cfg = _cfg(_maps(tmp_path))
    out = tmp_path / "a"
    summary = fit.run(cfg, out, quiet=True, log=lambda m: None)
    assert summary["generations"] == 3 and len(summary["unknown_cost"]) == len(COST_FEATURES)
    assert any(abs(x) > 1e-3 for x in summary["unknown_cost"])  # Adam moved them from zero
    lines = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [x["generation"] for x in lines] == [1, 2, 3] and all(0 <= x["fitness"] <= 1 for x in lines)
    written = (out / "unknown_cost.yaml").read_text()
    assert written == fit.weights_yaml(summary["unknown_cost"]) and "unknown_cost: [" in written
    # the fitted weights load as a window's
    C.resolve_fit({**C.presets.to_dict(cfg), "window": {"size": 16, "sweeps": 2,
                                                          "unknown_cost": summary["unknown_cost"]}})
    copy = rewound_copy(out, tmp_path / "b", keep_through=1)
    again = fit.run(cfg, copy, resume=True, quiet=True, log=lambda m: None)
    assert again["unknown_cost"] == summary["unknown_cost"]
    assert (copy / "metrics.jsonl").read_text().count("\n") == 3


def test_the_train_command_runs_a_fit_and_refuses_a_finished_folder(tmp_path, capsys, monkeypatch):
    from jaxnav import train

    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=1")  # what the command would set, undone

    maps = _maps(tmp_path)
    preset = tmp_path / "fit.yaml"
    preset.write_text(f"algo: field-fit\nname: t\ndata:\n  maps: {maps}\n  max_path_length: 40\n"
                      "window:\n  size: 16\n  sweeps: 1\ngenerations: 1\npairs: 1\nproblems: 8\n")
    out = tmp_path / "run"
    assert train.main(["--config", str(preset), "--out", str(out), "--quiet"]) == 0
    assert "unknown_cost: [" in capsys.readouterr().out
    assert train.main(["--config", str(preset), "--out", str(out), "--quiet"]) == 2  # exists: one-line error
    assert "\n" not in capsys.readouterr().err.strip()
    assert train.main(["--config", str(preset), "--init", "scratch"]) == 2
    assert "--init: not for a field-fit run" in capsys.readouterr().err
