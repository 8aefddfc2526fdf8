"""Game-like map generators and mixtures: seeded, one connected region, true scenario lengths."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from jaxnav.data.streams import SPLITS_FILE, map_category, pick_split_maps
from jaxnav.errors import ConfigError, JaxnavError
from jaxnav.generate import main
from jaxnav.maps import gamelike, mixture
from jaxnav.maps.generators import (
    GENERATORS,
    MAP_KINDS,
    MapSpec,
    generate_grid,
    generate_pair,
)
from jaxnav.maps.mapio import load_pair
from jaxnav.planning.optimal import astar, distance_field
from jaxnav.testing.maps import bfs_component_count
from jaxnav.testing.paths import astar_python

GAME_KINDS = ("rooms", "caves", "open")
PARAMS = {"rooms": (1, 4), "caves": (42, 48), "open": (5, 30)}


def test_registry_names_every_kind():
    assert set(GENERATORS) == set(MAP_KINDS) == {"maze", "random", *GAME_KINDS}
    assert all(GENERATORS[k] is gamelike.GENERATORS[k] for k in GAME_KINDS)


@pytest.mark.parametrize("kind", GAME_KINDS)
def test_seeded(kind):
    spec = MapSpec(kind, PARAMS[kind][1], 0, 72)
    a, b = generate_grid(spec, 5).blocked, generate_grid(spec, 5).blocked
    assert np.array_equal(a, b)
    assert not np.array_equal(a, generate_grid(spec, 6).blocked)
    assert not np.array_equal(a, generate_grid(MapSpec(kind, PARAMS[kind][1], 1, 72), 5).blocked)
    assert generate_grid(spec, 5).name == f"{kind}72-{PARAMS[kind][1]}-0"


@pytest.mark.parametrize("kind", GAME_KINDS)
@pytest.mark.parametrize("seed", range(4))
def test_one_region_under_the_move_rule(kind, seed):
    param = PARAMS[kind][seed % 2]
    blocked = GENERATORS[kind](64 + 8 * seed, 80, param, np.random.default_rng(seed))
    assert blocked.shape == (64 + 8 * seed, 80) and blocked.dtype == bool
    free = ~blocked
    assert free.sum() >= 0.15 * free.size
    assert bfs_component_count(free) == 1
    r, c = np.argwhere(free)[0]
    field = distance_field(blocked, (int(r), int(c)))  # 8 moves, no corner cutting
    assert np.isfinite(field[free]).all()


@pytest.mark.parametrize("kind", GAME_KINDS)
def test_scenarios_match_astar(kind):
    grid, scen = generate_pair(MapSpec(kind, PARAMS[kind][1], 2, 64), 11, max_bucket=15)
    assert len(scen) >= 100
    assert not grid.blocked[scen.start[:, 0], scen.start[:, 1]].any()
    assert not grid.blocked[scen.goal[:, 0], scen.goal[:, 1]].any()
    assert np.array_equal(scen.bucket, np.floor(scen.optimal / 4).astype(np.int32))
    for j in range(0, len(scen), 7):
        res = astar(grid.blocked, tuple(scen.start[j]), tuple(scen.goal[j]))
        assert res.length == pytest.approx(scen.optimal[j], rel=1e-9)
    for j in range(0, len(scen), 53):  # and the plain-Python reference
        length, _, _ = astar_python(grid.blocked, tuple(scen.start[j]), tuple(scen.goal[j]))
        assert length == pytest.approx(scen.optimal[j], rel=1e-9)


@pytest.mark.parametrize("density", (0, 5, 20, 40))
def test_open_density_within_bounds(density):
    rng = np.random.default_rng(density)
    covered = gamelike.scatter_obstacles(120, 96, density, rng).mean()
    assert density / 100 <= covered <= density / 100 + gamelike.OPEN_MAX_SIDE_FRAC ** 2 + 1e-9
    blocked = gamelike.open_grid(120, 96, density, np.random.default_rng(density))
    assert blocked.mean() >= density / 100  # fill_unreachable only adds walls


def test_caves_and_rooms_density_bounds():
    for seed in range(3):
        caves = gamelike.caves_grid(96, 96, 45, np.random.default_rng(seed))
        assert 0.25 <= caves.mean() <= 0.75
        rooms = gamelike.rooms_grid(96, 96, 3, np.random.default_rng(seed))
        assert 0.2 <= rooms.mean() <= 0.8
        assert rooms[0].all() and rooms[-1].all() and rooms[:, 0].all() and rooms[:, -1].all()


def test_cave_rule_against_a_loop():
    rng = np.random.default_rng(0)
    wall = rng.random((9, 11)) < 0.45
    counts = gamelike.wall_counts(wall)
    padded = np.pad(wall, 1, constant_values=True)
    for r in range(9):
        for c in range(11):
            assert counts[r, c] == padded[r:r + 3, c:c + 3].sum()
    assert np.array_equal(gamelike.smooth_caves(wall, 1), counts >= 5)


def test_bad_parameters_raise():
    rng = np.random.default_rng(0)
    with pytest.raises(JaxnavError, match="door width"):
        gamelike.rooms_grid(64, 64, 0, rng)
    with pytest.raises(JaxnavError, match="too small"):
        gamelike.rooms_grid(20, 64, 2, rng)
    with pytest.raises(JaxnavError, match="percentage"):
        gamelike.caves_grid(64, 64, 100, rng)
    with pytest.raises(JaxnavError, match="percentage"):
        gamelike.open_grid(64, 64, 61, rng)


# Digests of maze/random pairs made by the generator before the game-like kinds were added
# (commit 4bbfcdf): the existing kinds' outputs must stay bit-identical.
OLD_DIGESTS = {("maze", 4, 64): "7ec40e6c64842c3a", ("maze", 2, 45): "34d11ec28f3de29c",
               ("random", 25, 64): "ade1668820966672", ("random", 40, 50): "52fd633e6849d9e6"}


@pytest.mark.parametrize("kind, param, size", sorted(OLD_DIGESTS))
def test_maze_and_random_unchanged(kind, param, size):
    grid, scen = generate_pair(MapSpec(kind, param, 3, size), 7, max_bucket=20)
    h = hashlib.sha256(np.packbits(grid.blocked).tobytes())
    for a in (scen.start, scen.goal, scen.optimal, scen.bucket):
        h.update(np.ascontiguousarray(a).tobytes())
    assert h.hexdigest()[:16] == OLD_DIGESTS[kind, param, size]


# ---------------------------------------------------------------------------- mixtures


def test_parse_mix():
    assert mixture.parse_mix("maze:2, open-10:1") == (("maze", None, 2), ("open", 10, 1))
    assert mixture.format_mix(mixture.parse_mix("maze:2, open-10:1")) == "maze:2,open-10:1"
    for bad in ("", "maze", "maze:0", "lava:2", "open-x:1", "maze:2,,"):
        with pytest.raises(JaxnavError, match="mix"):
            mixture.parse_mix(bad)


def test_mixture_specs_proportions_and_streams():
    specs = mixture.mixture_specs("maze:3,caves:2,open-10:1,caves-50:1", size=64)
    train = [s.name for s in specs["train"]]
    assert train == ["maze64-4-0", "maze64-2-1", "maze64-4-2", "caves64-45-0", "caves64-42-1",
                     "open64-10-0", "caves64-50-2"]
    assert [s.name for s in specs["val"]] == ["maze64-4-3", "caves64-45-3", "open64-10-1"]
    names = train + [s.name for s in specs["val"]]
    assert len(set(names)) == len(names)


def test_write_mixture_and_pick_split_maps(tmp_path, capsys):
    assert main([str(tmp_path), "--mix", "rooms:1,caves:1,open:1", "--size", "48", "--max-bucket", "5"]) == 0
    doc = json.loads((tmp_path / SPLITS_FILE).read_text())
    assert doc["train"] == ["rooms48-4-0", "caves48-45-0", "open48-10-0"]
    splits = pick_split_maps(tmp_path)
    assert [p.name for p in splits["val"]] == ["rooms48-4-1.map.scen", "caves48-45-1.map.scen", "open48-10-1.map.scen"]
    for path in splits["train"] + splits["val"]:
        grid, scen = load_pair(path)
        assert bfs_component_count(~grid.blocked) == 1 and len(scen) > 0
    assert map_category("rooms48-4-0") == ("rooms", 4) and map_category("open512-10-3") == ("open", 10)
    (tmp_path / "open48-10-1.map.scen").unlink()
    with pytest.raises(JaxnavError, match="open48-10-1"):
        pick_split_maps(tmp_path)
    (tmp_path / SPLITS_FILE).write_text("{")
    with pytest.raises(JaxnavError, match="unreadable"):
        pick_split_maps(tmp_path)


def test_single_kind_command(tmp_path, capsys):
    assert main([str(tmp_path), "--kind", "caves", "--param", "44", "--size", "40", "--max-bucket", "3"]) == 0
    assert (tmp_path / "caves40-44-0.map.scen").is_file()


def test_config_mix_builds_the_cache_and_evaluation_drops_it(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from jaxnav.data import streams as dataset_module
    from jaxnav.evaluation.experiments import training_scenario_files
    from jaxnav.training.config import DataConfig, from_dict
    from jaxnav.training.trainer import load_streams

    seen = {}

    def fake_build(maps=None, **kw):  # the dataset itself is tested in test_dataset.py; here: which maps
        seen["splits"] = dataset_module.pick_split_maps(maps)
        return SimpleNamespace(train=list(range(kw["train_steps"])), val=list(range(kw["val_steps"])))

    monkeypatch.setattr(dataset_module, "build_datasets", fake_build)

    with pytest.raises(ConfigError, match="data.mix"):
        from_dict({"data": {"mix": "lava:1"}})
    with pytest.raises(ConfigError, match="not both"):
        from_dict({"data": {"mix": "caves:1", "maps": str(tmp_path)}})
    cfg = from_dict({"data": {"mix": "open:1", "mix_size": 40, "cache_dir": str(tmp_path),
                              "train_steps": 300, "val_steps": 60, "max_path_length": 40}})
    streams = load_streams(cfg.data, progress=False)
    assert len(streams.train) == 300 and len(streams.val) == 60
    assert [p.name for p in seen["splits"]["train"]] == ["open40-10-0.map.scen"]
    folder = mixture.mixture_folder("open:1", 40, tmp_path)
    assert (folder / SPLITS_FILE).is_file()
    trained = training_scenario_files(SimpleNamespace(config=cfg))
    assert {p.name for p in trained} == {"open40-10-0.map.scen", "open40-10-1.map.scen"}
    assert isinstance(cfg.data, DataConfig)


@pytest.mark.parametrize("preset", ("gamelike-mix", "gamelike-heavy", "gamelike-mix-lstm64", "gamelike-heavy-lstm64"))
def test_presets_load(preset):
    from pathlib import Path

    from jaxnav.training.config import load_yaml

    cfg = load_yaml(Path(__file__).resolve().parents[1] / "configs" / f"{preset}.yaml")
    assert cfg.data.maps is None and cfg.data.mix_size == 256
    kinds = {s.kind for s in mixture.mixture_specs(cfg.data.mix, cfg.data.mix_size)["train"]}
    assert kinds == set(MAP_KINDS)
