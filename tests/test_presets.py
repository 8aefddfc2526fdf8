"""The one config loader: preset names and folders, ``base:`` chains, the discriminator, every preset unchanged."""

from __future__ import annotations

import dataclasses
import glob
import importlib.resources
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from jaxnav.errors import ConfigError
from jaxnav.robot import config as robot_config
from jaxnav.training import config as C
from jaxnav.training import presets

REPO = Path(__file__).resolve().parents[1]
# Every preset's resolved config, computed from the files as they were before the folders and base: chains
# (git show e178227:configs/NAME.yaml, read by this loader, which the old readers agreed with key for key).
# Two entries were changed on purpose since (issue 18): best-small and best point at the best agent of their size,
# planner-small and planner-costed (the agents they named before are still memory-small and, renamed, ppo/best-ppo;
# between them best was planner); their models own their safety since issue 26 (safe_moves: true, which changes no
# trained weight and no move under the strict rules).
RESOLVED = json.loads((REPO / "tests" / "data" / "presets_resolved.json").read_text())
LOADERS = {"supervised": C.load_yaml, "ppo": C.resolve_ppo, "field-fit": C.resolve_fit,
           "occupancy": C.resolve_occupancy, "robot": robot_config.load}


def _resolved(source) -> tuple[str, dict]:
    kind = presets.read_kind(source)[0]
    return kind, presets.to_dict(LOADERS[kind](source))


def test_preset_names_are_unique_and_every_old_one_is_there():
    files = presets.preset_files()  # raises on a name used twice
    assert set(RESOLVED) <= set(files)  # new presets may come (a planner's); none of the old ones may go
    assert {p.parent.name for p in files.values()} >= {"configs", "paper", "levers", "ppo", "robot"}


# Settings added after the snapshot (issue 18: the planner kinds and the device teacher): absent from the old configs,
# they must resolve to their defaults there, so no old preset changes meaning.
# The field's learned cost map (window.unknown_cost) came later still: empty, the free-space field; then the coarse
# level of the memory (window.coarse, issue 24): size 0, none; then a model's own safety (safe_moves, issue 26): off.
_NO_COARSE = {"size": 0, "block": 8, "sweeps": 2, "wall_cost": 1.0}
NEW_SETTINGS = {"dagger.mixing": "problem",
                "dagger.window": {"size": 32, "sweeps": 4, "border": "all", "unknown_cost": [], "coarse": _NO_COARSE},
                "window": {"size": 64, "sweeps": 2, "border": "all", "unknown_cost": [], "coarse": _NO_COARSE},
                "field_scale": 4.0, "field_prior": 0.0, "unknown_cost": [], "coarse": _NO_COARSE, "safe_moves": False}


def _is_new_default(key: str, old, new) -> bool:
    last = key.split(".")[-1]
    short = key if key.startswith("dagger.") and last not in ("unknown_cost", "coarse") else last
    return old is None and short in NEW_SETTINGS and new == NEW_SETTINGS[short]


@pytest.mark.parametrize("name", sorted(RESOLVED))
def test_every_preset_resolves_to_its_old_config(name):
    kind, cfg = _resolved(name)
    assert kind == RESOLVED[name]["kind"]
    diffs = presets.differences(RESOLVED[name]["config"], cfg)
    assert [d for d in diffs if not _is_new_default(*d)] == []


@pytest.mark.parametrize("name", ["best", "best-ppo", "ppo", "robot-large", "gamelike-mix", "tiny"])
def test_old_path_new_path_and_name_are_the_same_preset(name):
    new = presets.preset_files()[name]
    old = REPO / "configs" / f"{name}.yaml"  # the layout before the folders
    found = {presets.find_preset(text).resolve() for text in (name, old, f"configs/{name}.yaml", f"{name}.yaml")}
    assert found == {new.resolve()}
    assert _resolved(old) == _resolved(new)


def test_base_values_written_here():
    best = C.resolve_ppo("best-ppo")  # base: ppo, four changes
    assert (best.name, best.supervised, best.ppo.num_updates, best.ppo.learning_rate) == (
        "best-ppo", "configs/best-dagger.yaml", 1000, 0.003)
    assert (best.ppo.num_envs, best.max_seconds, best.ppo.num_devices) == (1024, 1200.0, 0)  # from ppo.yaml
    field = C.load_yaml("dagger-field")  # dagger-field -> dagger -> inputs-masked: a chain of three
    assert (field.dagger.teacher, field.dagger.rounds, field.train.loss, field.data.train_steps) == (
        "field", 4, "masked", 102400)
    assert C.load_yaml("best-small").models == C.load_yaml("planner-small").models
    assert C.load_yaml("best").models == C.load_yaml("planner-costed").models
    costed, plain = C.load_yaml("planner-costed"), C.load_yaml("planner")  # planner-costed: planner + the cost map
    assert costed.models[0].window.unknown_cost == costed.dagger.window.unknown_cost != ()
    assert dataclasses.replace(costed.models[0], window=plain.models[0].window) == plain.models[0]


def test_base_merges_mappings_and_replaces_lists(tmp_path):
    (tmp_path / "a.yaml").write_text("name: a\ntrain:\n  epochs: 3\n  l1: 0.5\nmodels: [lstm, mlp]\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.yaml").write_text("base: ../a.yaml\nname: b\ntrain:\n  epochs: 5\nmodels: [mlp]\n")
    (tmp_path / "c.yaml").write_text("base: sub/b.yaml\ntrain:\n  batch_size: 2\n")
    cfg = C.resolve(tmp_path / "c.yaml", ["train.l1=0.25"])
    assert (cfg.name, cfg.train.epochs, cfg.train.batch_size, cfg.train.l1) == ("b", 5, 2, 0.25)
    assert [m.kind for m in cfg.models] == ["mlp"]
    (tmp_path / "d.yaml").write_text("base: paper-lstm\nname: d\n")  # a preset name
    assert C.resolve(tmp_path / "d.yaml") == C.Config(name="d")


@pytest.mark.parametrize("files, fragment", [
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "base: a.yaml\n"}, "makes a cycle (a.yaml -> b.yaml -> a.yaml)"),
    ({"a.yaml": "base: a.yaml\n"}, "makes a cycle (a.yaml -> a.yaml)"),
    ({"a.yaml": "base: nowhere.yaml\n"}, "base = 'nowhere.yaml': no such preset"),
    ({"a.yaml": "base: [1]\n"}, "base = [1]: expected a preset file or name"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "train:\n  epochz: 1\n"}, "unknown config key 'train.epochz'"),
    ({"a.yaml": "algo: sac\n"}, "algo = 'sac'"),
])
def test_bad_base_is_one_line_naming_the_file(tmp_path, files, fragment):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    with pytest.raises(ConfigError) as info:
        kind, _, _ = presets.read_kind(tmp_path / "a.yaml")
        LOADERS[kind](tmp_path / "a.yaml")
    msg = str(info.value)
    assert fragment in msg and "a.yaml" in msg and "\n" not in msg


def test_kind_of_reads_the_discriminator():
    assert presets.kind_of({}) == presets.kind_of({"algo": "supervised"}) == "supervised"
    assert presets.kind_of({"algo": "ppo"}) == "ppo" and presets.kind_of({"task": "robot"}) == "robot"
    assert presets.kind_of({"algo": "field-fit"}) == "field-fit"
    assert presets.kind_of({"algo": "occupancy"}) == "occupancy"
    for bad in ({"task": "boat"}, {"algo": "sac"}, {"task": "robot", "algo": "ppo"}):
        with pytest.raises(ConfigError):
            presets.kind_of(bad)


def test_a_missing_file_outside_configs_is_not_taken_for_a_preset(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        presets.find_preset(tmp_path / "tiny.yaml")  # same name as a preset, but a path elsewhere: an error


def test_preset_names_must_be_unique(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "y").mkdir()
    (tmp_path / "x" / "p.yaml").write_text("name: p\n")
    (tmp_path / "y" / "p.yaml").write_text("name: p\n")
    with pytest.raises(ConfigError, match="preset name 'p' is also"):
        presets.preset_files(tmp_path)


def test_one_set_syntax_for_every_config():
    assert C.resolve(None, ["models.lstm.hidden=16"]).model("lstm").hidden == 16
    ppo = C.resolve_ppo("ppo-tiny", ["model.hidden=8", "init=scratch", "max_seconds=none", "ppo.anneal_lr=false"])
    assert (ppo.model.hidden, ppo.init, ppo.max_seconds, ppo.ppo.anneal_lr) == (8, "scratch", None, False)
    robot = robot_config.load("robot", ["eval.bins=[0.5,2,4]", "train.keep=final"])
    assert (robot.eval.bins, robot.train.keep) == ((0.5, 2.0, 4.0), "final")
    for load, key in ((C.resolve, "train.epochz"), (C.resolve_ppo, "ppo.epochz"), (robot_config.load, "map.sizes")):
        with pytest.raises(ConfigError, match=f"unknown config key '{key}'"):
            load(None, [f"{key}=1"])


# ---------------------------------------------------------------------------- the presets as package data


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]


def _shipped_presets() -> set[Path]:
    """The files of configs/ that pyproject's package-data globs put into the wheel (setuptools' own expansion:
    ``glob(configs/PATTERN, recursive=True)``), relative to configs/."""
    root = REPO / _pyproject()["package-dir"][presets.PRESETS_PACKAGE]
    globs = _pyproject()["package-data"][presets.PRESETS_PACKAGE]
    return {Path(f).relative_to(root) for g in globs for f in glob.glob(str(root / g), recursive=True)}


def test_pyproject_ships_every_preset_and_every_package():
    setup = _pyproject()
    assert setup["package-dir"][presets.PRESETS_PACKAGE] == "configs"
    assert (REPO / "configs" / "__init__.py").is_file()  # a regular package: the editable finder needs the file
    wanted = {p.relative_to(REPO / "configs") for p in (REPO / "configs").rglob("*") if p.suffix in (".yaml", ".md")}
    assert wanted >= {Path("tiny.yaml"), Path("README.md"), Path("ppo/ppo.yaml"), Path("robot/robot.yaml")}
    assert wanted <= _shipped_presets()  # every preset and the README go into the wheel
    # packages is a list (find cannot see configs/ as jaxnav.configs): a new subpackage must be added to it, and so
    # must every folder of presets (else setuptools warns that Python sees it as a package it would leave out)
    found = {".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "jaxnav").rglob("__init__.py")}
    folders = {".".join((presets.PRESETS_PACKAGE, *p.relative_to(REPO / "configs").parts))
               for p in (REPO / "configs").rglob("*") if p.is_dir() and p.name != "__pycache__"}
    assert set(setup["packages"]) == found | {presets.PRESETS_PACKAGE} | folders


def test_presets_dir_is_the_package_data_of_this_tree(monkeypatch):
    assert presets.presets_dir() == REPO / "configs"
    installed = presets._package_data_dir()
    if installed is not None and installed.parent == REPO:  # this clone is the installed one (pip install -e .)
        assert presets.presets_dir() == Path(str(importlib.resources.files("jaxnav.configs")))
    package = REPO / "jaxnav"
    for found, expected in ((package / "configs", package / "configs"),  # a wheel: inside the package
                            (REPO / "configs", REPO / "configs"),  # an editable install of this clone
                            (Path("/elsewhere/configs"), REPO / "configs"),  # another tree's install: not its presets
                            (None, REPO / "configs")):  # not installed: this tree's configs/
        monkeypatch.setattr(presets, "_package_data_dir", lambda found=found: found)
        assert presets.presets_dir.__wrapped__() == expected


def test_every_preset_resolves_in_the_installed_layout(tmp_path):
    """jaxnav as a wheel installs it (the package, configs/ as jaxnav/configs with the files pyproject's globs
    ship), imported from outside the clone: every preset name and old path resolves there, base: chains too."""
    site = tmp_path / "site"
    shutil.copytree(REPO / "jaxnav", site / "jaxnav", ignore=shutil.ignore_patterns("__pycache__"))
    for rel in _shipped_presets() | {Path("__init__.py")}:
        (site / "jaxnav" / "configs" / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(REPO / "configs" / rel, site / "jaxnav" / "configs" / rel)
    names = sorted(presets.preset_files())
    script = (
        "import json, sys\n"
        "from jaxnav.training import presets\n"
        "out = {n: [str(presets.read_preset(n)[1]), str(presets.find_preset(f'configs/{n}.yaml'))] for n in sys.argv[1:]}\n"
        "out['/'] = [str(presets.presets_dir()), str(presets.find_preset('configs/levers/dagger.yaml'))]\n"
        "print(json.dumps(out))\n")
    env = {**os.environ, "PYTHONPATH": str(site)}
    done = subprocess.run([sys.executable, "-c", script, *names], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    shipped = site / "jaxnav" / "configs"
    assert out.pop("/") == [str(shipped), str(shipped / "levers" / "dagger.yaml")]
    assert {n: Path(a).relative_to(shipped) for n, (a, b) in out.items() if a == b} == {
        n: p.relative_to(REPO / "configs") for n, p in presets.preset_files().items()}
