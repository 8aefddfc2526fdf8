"""The typed config: presets, --set overrides, one-line errors for bad keys, types and values."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

import jaxnav.train as train
from jaxnav.agents.config import ModelConfig, input_size
from jaxnav.agents.networks import param_count, param_shapes
from jaxnav.errors import ConfigError
from jaxnav.training import config as C
from jaxnav.training.presets import read_kind

REPO = Path(__file__).resolve().parents[1]
ALL_PRESETS = sorted((REPO / "configs").rglob("*.yaml"))
ROBOT_PRESETS = [p for p in ALL_PRESETS if read_kind(p)[0] == "robot"]  # task: robot (jaxnav.robot.config)
PPO_PRESETS = [p for p in ALL_PRESETS if read_kind(p)[0] == "ppo"]  # algo: ppo (config.PPOConfig)
FIT_PRESETS = [p for p in ALL_PRESETS if read_kind(p)[0] == "field-fit"]  # algo: field-fit (config.FitConfig)
PRESETS = [p for p in ALL_PRESETS if read_kind(p)[0] == "supervised"]  # supervised grid runs
EXPECTED_PRESETS = {"paper-lstm", "paper-adadelta", "mlp", "lstm-deep-in", "lstm-deep-out", "lstm-stack", "tiny"}


def _lstm(n_in, h):
    return 4 * h * (n_in + h) + 4 * h


def _dense(n_in, n_out):
    return n_in * n_out + n_out


def expected_count(m: ModelConfig) -> int:
    """Parameter count from the layer sizes, by hand (11 inputs plus the extra ones)."""
    n_in = input_size(m)  # memory kinds: the crop features count as inputs of the same layers
    if m.kind.startswith("memory-"):
        m = dataclasses.replace(m, kind=m.kind.removeprefix("memory-"))
    prior = int(m.kind.startswith("planner-") and m.field_prior > 0)  # the planner's prior gain: one scalar
    if m.kind.startswith("planner-"):  # the field's 8 features count as inputs (in n_in) of the same layers
        return _by_layers(dataclasses.replace(m, kind=m.kind.removeprefix("planner-")), n_in) + prior
    return _by_layers(m, n_in)


def _by_layers(m: ModelConfig, n_in: int) -> int:
    if m.kind == "mlp":
        sizes = (n_in, *m.mlp_hidden, 8)
        return sum(_dense(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
    if m.kind == "lstm":
        return _lstm(n_in, m.hidden) + _dense(m.hidden, 8)
    if m.kind in ("gru", "gru-stack"):  # GRUCell: three input Dense (bias), three hidden (only hn has a bias)
        layers = m.stack_layers if m.kind == "gru-stack" else 1
        sizes = (n_in,) + (m.hidden,) * (layers - 1)
        return sum(3 * _dense(a, m.hidden) + 3 * m.hidden * m.hidden + m.hidden for a in sizes) + _dense(m.hidden, 8)
    if m.kind == "lstm-stack":
        return _lstm(n_in, m.hidden) + (m.stack_layers - 1) * _lstm(m.hidden, m.hidden) + _dense(m.hidden, 8)
    if m.kind == "lstm-deep-in":
        sizes = (n_in, *m.deep_dense)
        return sum(_dense(a, b) for a, b in zip(sizes[:-1], sizes[1:])) + _lstm(sizes[-1], m.hidden) + _dense(m.hidden, 8)
    sizes = (m.hidden, *m.deep_dense, 8)
    return _lstm(n_in, m.hidden) + sum(_dense(a, b) for a, b in zip(sizes[:-1], sizes[1:]))


def test_all_presets_exist():
    assert {p.stem for p in PRESETS} >= EXPECTED_PRESETS


def test_default_config_is_the_paper_preset():
    assert C.load_yaml(REPO / "configs" / "paper" / "paper-lstm.yaml") == C.Config()


@pytest.mark.parametrize("path", PRESETS, ids=lambda p: p.stem)
def test_every_preset_loads_and_has_the_right_parameter_counts(path):
    cfg = C.load_yaml(path)
    assert cfg.name == path.stem
    for m in cfg.models:
        count = param_count(param_shapes(m))
        assert count == expected_count(m)
        if m.kind == "lstm" and m.hidden == 12:
            assert count == 1256 if not m.extra_inputs else count <= 1640  # issue 10: paper size with new inputs
        if m.kind == "mlp" and m.mlp_hidden == (110, 80, 40) and not m.extra_inputs:
            assert count == 13768


@pytest.mark.parametrize("path", ROBOT_PRESETS + PPO_PRESETS, ids=lambda p: p.stem)
def test_robot_and_ppo_presets_load_with_their_own_readers(path):
    from jaxnav.robot import config as robot_config

    assert robot_config.is_robot_config(path) == (path in ROBOT_PRESETS)
    assert path.parent.name == ("robot" if path in ROBOT_PRESETS else "ppo")  # the folder says what a preset trains
    if path in ROBOT_PRESETS:
        assert robot_config.load(path).name == path.stem
    else:
        cfg = C.resolve_ppo(path)
        assert cfg.name == path.stem
        assert C.resolve(cfg.supervised).models  # its supervised stage is a preset that loads


@pytest.mark.parametrize("path", FIT_PRESETS, ids=lambda p: p.stem)
def test_field_fit_presets_load_with_their_own_reader(path):
    cfg = C.resolve_fit(path)
    assert cfg.name == path.stem and cfg.window.unknown_cost == ()  # it fits from the free-space field


@pytest.mark.parametrize("key,value", [("generations", "0"), ("pairs", "-1"), ("sigma", "0"), ("learning_rate", "nan"),
                                       ("problems", "0"), ("budgets", "[]"), ("window.sweeps", "0"),
                                       ("window.unknown_cost", "[1, 2]")])
def test_bad_field_fit_settings_are_one_line_errors(key, value):
    with pytest.raises(ConfigError, match=key.split(".")[-1]) as err:
        C.resolve_fit(FIT_PRESETS[0], [f"{key}={value}"])
    assert "\n" not in str(err.value)


def test_paper_presets_hold_tables_i_and_ii():
    for name in ("paper-lstm", "paper-adadelta"):
        cfg = C.load_yaml(REPO / "configs" / "paper" / f"{name}.yaml")
        assert (cfg.train.l1, cfg.train.seq_len) == (1e-5, 512)
        assert [m.kind for m in cfg.models] == ["lstm", "mlp"]
        assert (cfg.data.train_steps, cfg.data.val_steps, cfg.data.max_path_length) == (102400, 10240, 300.0)
    t = C.load_yaml(REPO / "configs" / "paper" / "paper-adadelta.yaml").train
    assert (t.optimizer, t.learning_rate, t.rho, t.schedule) == ("adadelta", 0.1, 0.95, "constant")


def test_yaml_round_trip(tmp_path):
    cfg = C.resolve(None, ["models=lstm-stack,mlp", "models.0.stack_layers=3", "train.epochs=7"])
    path = tmp_path / "c.yaml"
    path.write_text(C.to_yaml(cfg))
    assert C.load_yaml(path) == cfg


def test_set_parses_by_field_type():
    cfg = C.resolve(None, [
        "train.epochs=3", "train.l1=1e-4", "train.learning_rate=2", "data.maps=none", "data.label=astar",
        "models.mlp.mlp_hidden=64,32", "models.0.scale_inputs=false", "models.lstm.range_cap=20", "name=x",
    ])
    assert cfg.train.epochs == 3 and isinstance(cfg.train.epochs, int)
    assert cfg.train.l1 == 1e-4 and cfg.train.learning_rate == 2.0 and isinstance(cfg.train.learning_rate, float)
    assert cfg.data.maps is None and cfg.data.label == "astar" and cfg.name == "x"
    assert cfg.model("mlp").mlp_hidden == (64, 32)
    assert cfg.model("lstm").scale_inputs is False and cfg.model("lstm").range_cap == 20.0
    assert C.resolve(None, ["models=mlp"]).models == (ModelConfig(kind="mlp"),)


def test_preset_then_set(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("name: p\ntrain:\n  epochs: 4\n  l1: 1e-5\nmodels:\n  - lstm\n  - kind: mlp\n    name: small\n    mlp_hidden: [8]\n")
    cfg = C.resolve(path, ["train.epochs=9"])
    assert cfg.train.epochs == 9 and cfg.train.l1 == 1e-5 and cfg.train.batch_size == C.TrainConfig().batch_size
    assert [m.model_key for m in cfg.models] == ["lstm", "small"] and cfg.model("small").mlp_hidden == (8,)


@pytest.mark.parametrize(
    "sets, fragment",
    [
        (["train.epoch=3"], "unknown config key 'train.epoch'"),
        (["trian.epochs=3"], "unknown config key 'trian.epochs'"),
        (["train.epochs=three"], "train.epochs = 'three': expected an integer"),
        (["train.epochs=0"], "train.epochs = 0: must be >= 1"),
        (["train.l1=-1"], "train.l1 = -1.0: must be >= 0"),
        (["train.rho=1.5"], "train.rho = 1.5"),
        (["train.optimizer=sgd"], "train.optimizer = 'sgd': must be one of"),
        (["data.label=guess"], "data.label = 'guess'"),
        (["models.0.scale_inputs=maybe"], "expected true or false"),
        (["models.0.kind=transformer"], "models.0: kind 'transformer'"),
        (["models.9.hidden=3"], "only 2 models"),
        (["models.rnn.hidden=3"], "no model 'rnn'"),
        (["models=lstm,transformer"], "'transformer' is not one of"),
        (["models=lstm,lstm"], "two models named 'lstm'"),
        (["train=3"], "'train' is a section"),
        (["epochs"], "expected key=value"),
    ],
)
def test_bad_set_is_one_line_naming_it(sets, fragment):
    with pytest.raises(ConfigError) as info:
        C.resolve(None, sets)
    msg = str(info.value)
    assert fragment in msg and "\n" not in msg


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("train:\n  epochs: [1, 2]\n", "train.epochs = [1, 2]: expected an integer"),
        ("train:\n  batch_size: 2.5\n", "train.batch_size = 2.5: expected an integer"),
        ("train:\n  bogus: 1\n", "unknown config key 'train.bogus'"),
        ("colour: red\n", "unknown config key 'colour'"),
        ("models:\n  - kind: lstm\n    cells: 3\n", "unknown config key 'models.0.cells'"),
        ("train: [1]\n", "train: expected a mapping"),
        ("train:\n  epochs: 3\n bad indent: [\n", "unreadable YAML"),
        ("- 1\n- 2\n", "config: expected a mapping"),
        ("data:\n  val_steps: 0\n", "data.val_steps = 0: must be >= 1"),
    ],
)
def test_bad_yaml_is_one_line_naming_file_and_key(tmp_path, text, fragment):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        C.load_yaml(path)
    msg = str(info.value)
    assert fragment in msg and str(path) in msg and "\n" not in msg


def test_unreadable_yaml_names_the_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: a\ntrain:\n  epochs: 3\n  l1: [\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml:\d+: unreadable YAML"):
        C.load_yaml(path)


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--config", "nope.yaml"], "nope.yaml: no such config file"),
        (["--maps", "/no/such/maps"], "/no/such/maps: no such maps folder"),
        (["--set", "train.epochs=x"], "train.epochs = 'x': expected an integer"),
        (["--set", "nokey"], "expected key=value"),
        (["--set", "data.maps=/no/such/dir"], "data.maps = '/no/such/dir': no such maps folder"),
        (["--resume"], "--resume needs --out"),
        (["--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_cli_bad_values_exit_2_with_one_line(argv, fragment, capsys):
    assert train.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and fragment in err and "\n" not in err


def test_differences_names_keys():
    a = C.Config()
    b = dataclasses.replace(a, train=dataclasses.replace(a.train, l1=0.0))
    assert C.differences(a, b) == [("train.l1", 1e-5, 0.0)]
    assert C.differences(a, b, ignore=("train.l1",)) == []
