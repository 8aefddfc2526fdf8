"""The robot's LSTM, its trainer, the online evaluation and the command wiring, on a tiny config."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from jaxnav.errors import ConfigError
from jaxnav.robot import config as C
from jaxnav.robot import model as M

TINY = {
    "task": "robot", "name": "tiny-robot",
    "map": {"width_m": 4.0, "height_m": 3.0, "resolution": 0.1, "furniture_per_room": 2},
    "teacher": {"radius": 0.15, "margin": 0.05, "max_distance": 3.5},
    "data": {"train_samples": 200, "val_samples": 60},
    "train": {"seq_len": 10, "batch_size": 4, "epochs": 8, "learning_rate": 0.03, "schedule": "cosine",
              "augment": "mirror"},
    "eval": {"bins": [0.5, 1.5, 3.0], "problems_per_bin": 3, "pictures": 2, "min_budget": 5, "budget_factor": 1.5},
}


def test_step_matches_sequence_logits():
    params = M.init_params(jax.random.key(0), 6)
    x = jax.random.normal(jax.random.key(1), (3, 7, 12)) * 2
    reset = jnp.zeros((3, 7), bool).at[:, 0].set(True).at[1, 4].set(True)
    seq = np.asarray(jax.jit(lambda p, a, r: M.sequence_logits(p, M.Scaling(), a, r))(params, x, reset))
    step = jax.jit(lambda c, xt: M.step_logits(params, M.Scaling(), c, xt))
    for s in range(3):
        carry = M.init_carry(6)
        for t in range(7):
            if reset[s, t]:
                carry = M.init_carry(6)
            carry, logits = step(carry, x[s, t])
            np.testing.assert_allclose(seq[s, t], logits, atol=1e-5)


def test_mirror_reflects_sections_angles_and_turns():
    from jaxnav.robot.traces import Dataset
    from jaxnav.robot.training import mirror

    x = np.zeros((3, 12), np.float32)
    x[:, :8] = np.arange(24).reshape(3, 8)
    x[:, 8:11] = [[2.0, 0.5, -3.0], [1.0, -1.2, 0.1], [4.0, 0.0, 2.0]]
    x[:, 11] = [1, 4, 0]
    ds = Dataset(x, np.int32([2, 3, 0]), np.array([True, False, False]))
    m = mirror(ds)
    np.testing.assert_array_equal(m.states[0, :8], np.arange(8)[::-1])
    np.testing.assert_array_equal(m.states[:, 8:11], x[:, 8:11] * [1, -1, -1])
    np.testing.assert_array_equal(m.states[:, 11], [3, 2, 0])  # +45 -> -45, -90 -> +90, straight stays
    np.testing.assert_array_equal(m.labels, [4, 1, 0])
    back = mirror(m)
    np.testing.assert_array_equal(back.states, x)
    np.testing.assert_array_equal(back.labels, ds.labels)


def test_config_errors_name_the_key(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("task: robot\ntrain:\n  epoks: 3\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: unknown config key 'train.epoks'"):
        C.load(p)
    with pytest.raises(ConfigError, match="train.epochs = 'x': expected an integer"):
        C.load(None, ["train.epochs=x"])
    assert C.load(None, ["eval.turn_sign=-1"]).eval.turn_sign == -1.0
    with pytest.raises(ConfigError, match="train.augment = 'flip'"):
        C.load(None, ["train.augment=flip"])
    assert C.load("configs/robot/robot.yaml").train.augment == "mirror"
    assert C.load("configs/robot-faithful.yaml").train.augment == "none"
    for preset in ("configs/robot/robot.yaml", "configs/robot-faithful.yaml", "robot-large"):  # old path, name
        assert C.load(preset).task == "robot" and C.is_robot_config(preset)
    faithful = C.load("configs/robot-faithful.yaml")
    assert (faithful.labels.lag, faithful.labels.wrap_yaw, faithful.labels.round_ranges, faithful.eval.turn_sign,
            faithful.labels.goal_angle) == (1, False, True, -1.0, "world")
    assert C.from_dict(yaml.safe_load(C.to_yaml(faithful))) == faithful


@pytest.mark.slow
def test_train_then_evaluate_through_the_commands(tmp_path, capsys, monkeypatch):
    import shutil

    import jaxnav.evaluate as grid_evaluate
    import jaxnav.train as grid_train
    from jaxnav.robot import training

    monkeypatch.setattr(training, "CHECKPOINT_EVERY", 3)  # checkpoints after epochs 3, 6 and 8 (the last 2 kept)
    cfg_path = tmp_path / "tiny.yaml"
    cfg_path.write_text(yaml.safe_dump(TINY))
    run = tmp_path / "run"
    assert grid_train.main(["--config", str(cfg_path), "--out", str(run), "--quiet"]) == 0
    killed = tmp_path / "killed"  # the run as a kill after epoch 7 leaves it: checkpoint 6, no summary
    shutil.copytree(run, killed)
    for name in ("summary.json", "params.npz", "checkpoints/8"):
        shutil.rmtree(killed / name) if (killed / name).is_dir() else (killed / name).unlink()
    assert grid_train.main(["--out", str(killed), "--resume", "--quiet"]) == 0  # its own config.yaml
    a, b = np.load(run / "params.npz"), np.load(killed / "params.npz")
    assert sorted(a) == sorted(b) and all(np.array_equal(a[k], b[k]) for k in a)
    assert (killed / "metrics.jsonl").read_text().count("\n") == 8
    assert "validation accuracy" in capsys.readouterr().out
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert len(records) == 8
    assert records[-1]["train_loss"] < 0.8 * records[0]["train_loss"]  # it learns
    summary = json.loads((run / "summary.json").read_text())
    assert summary["train_samples"] == 200 and summary["val_samples"] == 60
    assert yaml.safe_load((run / "config.yaml").read_text())["task"] == "robot"
    assert grid_train.main(["--config", str(cfg_path), "--out", str(run), "--quiet"]) == 2  # finished run kept

    assert grid_evaluate.main(["--run", str(run), "--json"]) == 0
    out = capsys.readouterr().out
    line = json.loads(out.strip().splitlines()[-1])
    assert line["task"] == "robot" and sum(b["problems"] for b in line["bins"]) == 6
    payload = json.loads((run / "results.json").read_text())
    assert payload["summary"]["all"]["problems"] == 6
    assert (run / "results.md").read_text().startswith("# Robot run `tiny-robot`")
    assert (run / "eval" / "robot-examples.png").stat().st_size > 0
    assert (run / "eval" / "robot-success.png").stat().st_size > 0


def test_evaluate_missing_run_is_one_line_error(tmp_path, capsys):
    import jaxnav.evaluate as grid_evaluate

    (tmp_path / "config.yaml").write_text("task: robot\n")  # a robot run folder without its parameters
    assert grid_evaluate.main(["--run", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "params.npz" in err and err.count("\n") == 1


def test_dispatch_only_takes_robot_configs(tmp_path):
    from jaxnav.evaluate import run_kind
    from jaxnav.training.presets import kind_of, read_preset

    assert kind_of(read_preset("configs/robot.yaml")[0]) == "robot"  # an old path: the preset of that name
    assert kind_of(read_preset("configs/robot/robot-faithful.yaml")[0]) == "robot"
    assert kind_of(read_preset("configs/tiny.yaml")[0]) == "supervised"
    assert run_kind(tmp_path) == "supervised"  # no config.yaml: the grid loader names what is missing
    (tmp_path / "config.yaml").write_text("task: robot\n")
    assert run_kind(tmp_path) == "robot"
    (tmp_path / "config.yaml").write_text("task: boat\n")
    with pytest.raises(ConfigError, match="task = 'boat'"):
        run_kind(tmp_path)


def test_weight_decay_spares_biases_and_cosine_ends_at_zero():
    import optax

    from jaxnav.robot.training import optimizer_spec
    from jaxnav.training.optim import make_optimizer

    params = {"out": {"w": jnp.ones(2), "b": jnp.ones(2)}}
    zero = jax.tree_util.tree_map(jnp.zeros_like, params)
    opt = make_optimizer(optimizer_spec(C.TrainConfig(learning_rate=0.1, weight_decay=0.5), 10))
    upd, _ = opt.update(zero, opt.init(params), params)
    new = optax.apply_updates(params, upd)
    assert float(new["out"]["w"][0]) == pytest.approx(0.95) and float(new["out"]["b"][0]) == 1.0
    opt = make_optimizer(optimizer_spec(C.TrainConfig(learning_rate=0.1, schedule="cosine"), 1))
    grads = jax.tree_util.tree_map(jnp.ones_like, params)
    state = opt.init(params)
    first, state = opt.update(grads, state, params)
    second, _ = opt.update(grads, state, params)
    assert float(first["out"]["w"][0]) == pytest.approx(-0.1, rel=1e-4) and float(second["out"]["w"][0]) == 0.0


@pytest.mark.parametrize("content", [b"", b"not an archive", b"PK\x03\x04" + b"x" * 40])
def test_damaged_params_is_one_line_error(tmp_path, content):
    from jaxnav.errors import JaxnavError

    path = tmp_path / "params.npz"
    path.write_bytes(content)
    with pytest.raises(JaxnavError) as info:
        M.load_params(path)
    msg = str(info.value)
    assert str(path) in msg and "not a NumPy .npz archive" in msg and "\n" not in msg and "pickle" not in msg


def test_rollout_sections_come_from_the_chosen_scanner():
    from jaxnav.robot import features as F
    from jaxnav.robot import lidar
    from jaxnav.robot.evaluation import make_rollout
    from jaxnav.robot.world import Pose

    blocked = np.zeros((30, 40), bool)
    blocked[12:15, 20:30] = True
    sm = lidar.prepare(blocked, 0.1)
    starts = jnp.float32([[1.0, 1.0, 0.4], [3.2, 2.2, -2.0]])
    goals, budgets = jnp.float32([[3.5, 2.5], [0.5, 0.5]]), jnp.int32([3, 3])
    params = M.init_params(jax.random.key(0), 4)
    for beams in (180,):  # 720 (equal blocks) is section_means itself, as before
        scan = lidar.with_beams(lidar.ScanSettings(resolution=0.1), beams)
        fn = make_rollout(sm, scan, 0.15, M.Scaling(), "relative", 1.0, 0.3, 0.25, 1)
        *_, sections = fn(params, starts, goals, budgets)
        ranges = np.asarray(lidar.scan_many(sm, scan, Pose(starts[:, 0], starts[:, 1], starts[:, 2])))
        for i in range(2):  # step 0's sections are those of the start pose's scan, averaged as a ROS scan would be
            want = F.laserscan_sections(ranges[i], -np.pi / 2, np.pi / beams)
            np.testing.assert_allclose(np.asarray(sections)[0, i], want, rtol=1e-5)


def test_evaluate_with_several_scanners(tmp_path, capsys):
    from jaxnav.evaluate import main as evaluate_main
    from jaxnav.robot.training import run

    cfg = C.from_dict({**TINY, "data": {"train_samples": 60, "val_samples": 30}, "train": {**TINY["train"], "epochs": 1},
                       "eval": {**TINY["eval"], "problems_per_bin": 2}})
    run(cfg, tmp_path / "run", progress=False, log=lambda *_: None)
    assert evaluate_main(["--run", str(tmp_path / "run"), "--no-plots", "--beams", "180,720", "--json"]) == 0
    out = capsys.readouterr().out
    assert "180 beams: success within_3m " in out and "720 beams: success within_3m " in out
    payload = json.loads((tmp_path / "run" / "results.json").read_text())
    assert [r["beams"] for r in payload["scanners"]] == [180, 720]
    assert payload["scanners"][1]["summary"] == payload["summary"]  # the trained 720-beam scanner's results
    assert payload["scanners"][1]["bins"] == payload["bins"]
    assert all(r["summary"]["all"]["problems"] == 4 for r in payload["scanners"])
    assert json.loads(out.strip().splitlines()[-1])["scanners"] == payload["scanners"]
    assert "| 180 | " in (tmp_path / "run" / "results.md").read_text()
    for bad, what in (("7", "'7' is not a beam count"), ("180,x", "'x' is not a beam count"), ("", "'' is not")):
        assert evaluate_main(["--run", str(tmp_path / "run"), "--beams", bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: argument --beams: ") and what in err and err.count("\n") == 1
