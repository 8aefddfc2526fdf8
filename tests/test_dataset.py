"""Table I datasets and the disk cache, on tiny generated maps."""

from __future__ import annotations

import json
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import write_split_plan_maps

import jaxnav.dataset as dataset_cmd
from jaxnav.data import cache
from jaxnav.data.cache import CacheWarning
from jaxnav.data.streams import StepStream, build_datasets, pick_split_maps
from jaxnav.errors import ConfigError, JaxnavError
from jaxnav.maps.generators import MapSpec, generate_pair, write_pair
from jaxnav.maps.mapio import load_pair
from jaxnav.moves import DCOL, DROW, STEP_COST, move_legal
from jaxnav.planning.optimal import astar, distance_field, field_action
from jaxnav.sim.sensing import initial_prev_action, observe
from jaxnav.testing.paths import astar_python, ray_walk_ranges

SIZE = 40
TINY = dict(train_steps=600, val_steps=150, max_path_length=40.0)


@pytest.fixture(scope="session")
def tiny_maps(tmp_path_factory):
    """A Moving AI-style folder of the 8 tiny maps Table I's split plan asks for."""
    return write_split_plan_maps(tmp_path_factory.mktemp("maps"), size=SIZE, paths=3, max_bucket=15)


@pytest.fixture(scope="session")
def built(tiny_maps, tmp_path_factory):
    root = tmp_path_factory.mktemp("cache")
    return build_datasets(maps=tiny_maps, cache_dir=root, seed=1, label="field", **TINY), root


def path_ranges(stream: StepStream):
    begin, end = stream.path_bounds()
    return list(zip(begin.tolist(), end.tolist()))


def test_split_maps_follow_the_plan(tiny_maps, movingai):
    picked = pick_split_maps(tiny_maps)
    assert [p.name for p in picked["train"]] == [
        "maze40-4-0.map.scen", "maze40-4-1.map.scen", "maze40-2-0.map.scen",
        "random40-25-0.map.scen", "random40-40-0.map.scen"]
    assert [p.name for p in picked["val"]] == ["maze40-4-2.map.scen", "maze40-2-1.map.scen", "random40-25-1.map.scen"]
    real = pick_split_maps(movingai)
    assert [p.name[:-9] for p in real["train"]] == ["maze512-4-0", "maze512-4-1", "maze512-2-0",
                                                    "random512-25-0", "random512-40-0"]
    assert [p.name[:-9] for p in real["val"]] == ["maze512-4-2", "maze512-2-1", "random512-25-1"]


def test_sizes_flags_and_paths(built):
    data, _ = built
    for stream, steps, maps in ((data.train, 600, 5), (data.val, 150, 3)):
        assert len(stream) == steps and stream.obs.shape == (steps, 11) and stream.obs.dtype == np.float32
        assert stream.action.dtype == np.int32 and stream.path_start.dtype == bool
        assert len(stream.map_names) == maps and set(np.unique(stream.map_index)) == set(range(maps))
        assert stream.path_start[0] and stream.num_paths > 3
        assert stream.label_source == "field"
    assert not set(data.train.map_names) & set(data.val.map_names)


def test_labels_are_legal_and_lead_to_the_goal(built, tiny_maps):
    data, _ = built
    for stream in (data.train, data.val):
        grids = {g.name: g for g, _ in (load_pair(tiny_maps / f"{n}.map.scen") for n in stream.map_names)}
        spans = path_ranges(stream)
        for p, (lo, hi) in enumerate(spans):
            grid = grids[stream.map_names[stream.map_index[lo]]]
            assert (stream.map_index[lo:hi] == stream.map_index[lo]).all()
            assert (stream.goal[lo:hi] == stream.goal[lo]).all()
            r, c = (int(v) for v in stream.pos[lo])
            for t in range(lo, hi):
                assert (r, c) == tuple(stream.pos[t])
                k = int(stream.action[t])
                assert move_legal(grid.blocked, r, c, k)
                r, c = r + int(DROW[k]), c + int(DCOL[k])
            whole = p < len(spans) - 1 or not stream.last_path_cut
            if whole:
                assert (r, c) == tuple(stream.goal[lo])  # following the labels reaches the goal
                ref, _, _ = astar_python(grid.blocked, stream.pos[lo], stream.goal[lo])
                assert abs(STEP_COST[stream.action[lo:hi]].sum() - ref) < 1e-9  # an optimal path
                assert ref <= TINY["max_path_length"]


def test_obs_equal_observe_one_step_at_a_time(built, tiny_maps):
    data, _ = built
    stream = data.train
    rng = np.random.default_rng(0)
    sample = np.concatenate([np.flatnonzero(stream.path_start)[:5], rng.choice(len(stream), 25, replace=False)])
    grids = [load_pair(tiny_maps / f"{n}.map.scen")[0] for n in stream.map_names]
    for t in sample.tolist():
        blocked = grids[stream.map_index[t]].blocked
        r, c = (int(v) for v in stream.pos[t])
        ranges = ray_walk_ranges(blocked, r, c)
        assert np.allclose(stream.obs[t, :8], ranges, rtol=0, atol=1e-5)
        if stream.path_start[t]:
            prev = int(initial_prev_action(stream.pos[t], stream.goal[t]))
        else:
            prev = int(stream.action[t - 1])
        expect = np.asarray(observe(ranges.astype(np.float32), stream.pos[t], stream.goal[t], prev))
        assert np.allclose(stream.obs[t], expect, rtol=1e-6, atol=1e-6), t
        assert stream.obs[t, 10] == prev


def test_field_labels_are_the_field_tie_break(built, tiny_maps):
    data, _ = built
    stream = data.val
    grids = [load_pair(tiny_maps / f"{n}.map.scen")[0] for n in stream.map_names]
    for lo, hi in path_ranges(stream)[:6]:
        blocked = grids[stream.map_index[lo]].blocked
        goal = tuple(stream.goal[lo])
        field = distance_field(blocked, goal)
        for t in range(lo, hi):
            assert stream.action[t] == field_action(blocked, field, stream.pos[t], goal)


def test_astar_label_source(tiny_maps, tmp_path):
    data = build_datasets(maps=tiny_maps, cache_dir=tmp_path, seed=1, label="astar", **TINY)
    stream = data.val
    assert stream.label_source == "astar"
    grids = [load_pair(tiny_maps / f"{n}.map.scen")[0] for n in stream.map_names]
    spans = path_ranges(stream)
    for lo, hi in spans[:-1]:
        res = astar(grids[stream.map_index[lo]].blocked, stream.pos[lo], stream.goal[lo])
        assert np.array_equal(stream.action[lo:hi], res.actions)
        assert np.array_equal(stream.pos[lo:hi], res.cells[:-1])


def test_weighted_astar_label_source_is_the_default(tiny_maps, tmp_path):
    data = build_datasets(maps=tiny_maps, cache_dir=tmp_path, seed=1, **TINY)
    stream = data.val
    assert stream.label_source == "wastar"
    grids = [load_pair(tiny_maps / f"{n}.map.scen")[0] for n in stream.map_names]
    longer = 0
    for lo, hi in path_ranges(stream)[:-1]:
        blocked = grids[stream.map_index[lo]].blocked
        res = astar(blocked, stream.pos[lo], stream.goal[lo], weight=25.0)
        assert np.array_equal(stream.action[lo:hi], res.actions)
        assert np.array_equal(stream.pos[lo:hi], res.cells[:-1])
        ref_w, _, _ = astar_python(blocked, stream.pos[lo], stream.goal[lo], weight=25.0)
        optimal, _, _ = astar_python(blocked, stream.pos[lo], stream.goal[lo])
        length = STEP_COST[stream.action[lo:hi]].sum()
        assert abs(length - ref_w) < 1e-9 and length >= optimal - 1e-9
        longer += length > optimal + 1e-9
    assert longer > 0  # the weighted teacher is not optimal everywhere


def test_reproducible_from_the_seed(built, tiny_maps, tmp_path):
    data, _ = built
    again = build_datasets(maps=tiny_maps, cache_dir=tmp_path / "a", seed=1, label="field", **TINY)
    for name in ("obs", "action", "path_start", "pos", "goal", "map_index"):
        assert np.array_equal(getattr(again.train, name), getattr(data.train, name))
    other = build_datasets(maps=tiny_maps, cache_dir=tmp_path / "a", seed=2, label="field", **TINY)
    assert other.info["train"]["cache"] == "miss"
    assert not np.array_equal(other.train.pos, data.train.pos)


def test_range_cap(tiny_maps, tmp_path):
    data = build_datasets(maps=tiny_maps, cache_dir=tmp_path, seed=1, range_cap=3.0, **TINY)
    assert data.train.obs[:, :8].max() <= 3.0 and data.train.range_cap == 3.0
    assert (data.train.obs[:, :8] == 3.0).any()


def test_cache_hit_corruption_and_settings(built, tiny_maps, tmp_path):
    data, root = built
    assert data.info["train"]["cache"] in ("miss", "hit")
    again = build_datasets(maps=tiny_maps, cache_dir=root, seed=1, label="field", **TINY)
    assert again.info["train"]["cache"] == again.info["val"]["cache"] == "hit"
    assert np.array_equal(again.train.obs, data.train.obs)
    path = again.info["train"]["file"]
    good = open(path, "rb").read()

    def rebuilt_after(damage: bytes, match: str):
        with open(path, "wb") as fh:
            fh.write(damage)
        with pytest.warns(CacheWarning, match=match):
            out = build_datasets(maps=tiny_maps, cache_dir=root, seed=1, label="field", **TINY)
        assert out.info["train"]["cache"] == "miss" and out.info["val"]["cache"] == "hit"
        assert np.array_equal(out.train.obs, data.train.obs)
        assert open(path, "rb").read() == good  # rebuilt identically

    mid = len(good) // 2
    flipped = good[:mid] + bytes([good[mid] ^ 0xFF]) + good[mid + 1:]
    rebuilt_after(flipped, "rebuilding")
    rebuilt_after(good[: len(good) // 3], "unreadable")
    rebuilt_after(b"", "unreadable")
    # a changed setting is another entry: a miss, and the old one stays valid
    changed = build_datasets(maps=tiny_maps, cache_dir=root, seed=1, **{**TINY, "max_path_length": 30.0})
    assert changed.info["train"]["cache"] == "miss" and changed.info["train"]["file"] != path
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert build_datasets(maps=tiny_maps, cache_dir=root, seed=1, label="field", **TINY).info["train"]["cache"] == "hit"


def test_cache_key_covers_the_map_contents(tiny_maps, tmp_path):
    import shutil

    folder = tmp_path / "maps"
    shutil.copytree(tiny_maps, folder)
    first = build_datasets(maps=folder, cache_dir=tmp_path / "c", seed=1, **TINY)
    # the same names, another maze: another key
    write_pair(folder, *generate_pair(MapSpec("maze", 4, 2, SIZE), 99, max_bucket=15))
    second = build_datasets(maps=folder, cache_dir=tmp_path / "c", seed=1, **TINY)
    assert second.info["train"]["cache"] == "hit" and second.info["val"]["cache"] == "miss"
    assert first.info["val"]["file"] != second.info["val"]["file"]


def test_bad_settings(tiny_maps, tmp_path):
    with pytest.raises(ConfigError, match="label source"):
        build_datasets(maps=tiny_maps, cache_dir=tmp_path, label="dijkstra", **TINY)
    with pytest.raises(ConfigError, match="train_steps"):
        build_datasets(maps=tiny_maps, cache_dir=tmp_path, **{**TINY, "train_steps": 0})
    with pytest.raises(ConfigError, match="max_path_length"):
        build_datasets(maps=tiny_maps, cache_dir=tmp_path, **{**TINY, "max_path_length": float("nan")})
    with pytest.raises(JaxnavError, match="only .* steps"):
        build_datasets(maps=tiny_maps, cache_dir=tmp_path, **{**TINY, "val_steps": 10**6})
    (tmp_path / "few").mkdir()
    write_pair(tmp_path / "few", *generate_pair(MapSpec("maze", 2, 0, 20), 1, max_bucket=3))
    with pytest.raises(JaxnavError, match="needs 8 scenario files"):
        build_datasets(maps=tmp_path / "few", cache_dir=tmp_path)
    with pytest.raises(JaxnavError, match="no such folder"):
        build_datasets(maps=tmp_path / "absent", cache_dir=tmp_path)


def test_listed_length_is_checked(tiny_maps, tmp_path):
    import shutil

    folder = tmp_path / "maps"
    shutil.copytree(tiny_maps, folder)
    scen = folder / "maze40-2-1.map.scen"
    lines = scen.read_text().splitlines()
    fields = lines[5].split("\t")
    fields[8] = f"{float(fields[8]) + 0.5:.8f}"  # a wrong listed optimum on line 6
    lines[5] = "\t".join(fields)
    scen.write_text("\n".join(lines) + "\n")
    with pytest.raises(JaxnavError, match=r"maze40-2-1.map.scen:6: listed optimal length"):
        build_datasets(maps=folder, cache_dir=tmp_path / "c", seed=1, **{**TINY, "val_steps": 10**6})  # solves all


def test_stream_arrays_round_trip(built):
    data, _ = built
    back = StepStream.from_arrays(data.val.to_arrays())
    assert back.map_names == data.val.map_names and back.label_source == data.val.label_source
    assert back.range_cap is None and back.last_path_cut == data.val.last_path_cut
    assert np.array_equal(back.obs, data.val.obs) and np.array_equal(back.path_start, data.val.path_start)
    assert back.label_counts().sum() == len(back)


def test_cli_builds_then_hits(tiny_maps, tmp_path, capsys):
    argv = ["--maps", str(tiny_maps), "--cache-dir", str(tmp_path), "--seed", "5", "--label-source", "astar",
            "--train-steps", "300", "--val-steps", "100", "--max-length", "40", "--no-progress"]
    assert dataset_cmd.main(argv) == 0
    out = capsys.readouterr().out
    assert "training: 300 steps" in out and "validation: 100 steps" in out and "cache miss" in out
    assert "labels from astar" in out
    assert dataset_cmd.main(argv) == 0
    assert capsys.readouterr().out.count("cache hit") == 2


@pytest.mark.parametrize("argv,fragment", [
    (["--maps", "/nonexistent/folder"], "/nonexistent/folder: no such folder"),
    (["--seed", "-1"], ">= 0"),
    (["--seed", "x"], "integer >= 0, got 'x'"),
    (["--label-source", "dijkstra"], "--label-source"),
    (["--train-steps", "0"], "positive"),
    (["--val-steps", "1.5"], "positive integer, got '1.5'"),
    (["--max-length", "-3"], "positive"),
    (["--max-length", "inf"], "positive"),
    (["--range-cap", "nan"], "positive"),
    (["--bogus"], "unrecognized"),
])
def test_cli_bad_values(argv, fragment, capsys):
    assert dataset_cmd.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and fragment in err


# ---------------------------------------------------------------------------- the cache module


def test_cache_dir_precedence(tmp_path, monkeypatch):
    monkeypatch.setenv("JAXNAV_CACHE", str(tmp_path / "env"))
    assert cache.cache_dir(tmp_path / "arg") == tmp_path / "arg"
    assert cache.cache_dir() == tmp_path / "env"
    monkeypatch.delenv("JAXNAV_CACHE")
    import platformdirs

    assert cache.cache_dir() == Path(platformdirs.user_cache_dir("jaxnav"))


def test_cache_save_load_and_checks(tmp_path):
    parts = {"a": 1, "maps": [["m", "abc"]]}
    built = []

    def build():
        built.append(1)
        return {"x": np.arange(6, dtype=np.int32).reshape(2, 3), "s": np.array("text")}

    arrays, hit = cache.cached("thing", parts, build, tmp_path)
    assert not hit and built == [1]
    arrays2, hit2 = cache.cached("thing", parts, build, tmp_path)
    assert hit2 and built == [1] and np.array_equal(arrays2["x"], arrays["x"]) and str(arrays2["s"]) == "text"
    _, hit3 = cache.cached("thing", {**parts, "a": 2}, build, tmp_path)
    assert not hit3 and built == [1, 1]
    _, hit4 = cache.cached("thing", parts, build, tmp_path, refresh=True)
    assert not hit4
    path = cache.entry_path("thing", parts, tmp_path)
    # a valid zip whose arrays do not match the embedded checksum
    with np.load(path) as data:
        items = {k: data[k] for k in data.files}
    items["x"] = items["x"] + 1
    np.savez(path, **items)
    with pytest.warns(CacheWarning, match="checksum mismatch"):
        assert cache.load(path, cache.cache_meta("thing", parts)) is None
    # stale: the right checksum, another format version
    cache.save(path, {"x": np.zeros(2)}, {**cache.cache_meta("thing", parts), "format": -1})
    with pytest.warns(CacheWarning, match="stale"):
        assert cache.load(path, cache.cache_meta("thing", parts)) is None
    assert cache.load(tmp_path / "absent.npz") is None
    with pytest.raises(ValueError, match="reserved"):
        cache.save(tmp_path / "r.npz", {"__meta__": np.zeros(1)}, {})
    assert zipfile.is_zipfile(path) and json.loads(str(np.load(path)["__meta__"]))["format"] == -1


def test_earlier_release_folder_with_water(tmp_path, terrain_rows):
    """A training folder of the earlier release's pairs (water, 2-decimal lengths) builds: the problems on water
    are left out (the simulator does not model them) and the listed lengths are checked to their digits."""
    from conftest import WATER_PROBLEMS, legacy_problems, write_legacy_pair

    folder = tmp_path / "wc3"
    for i in range(8):
        write_legacy_pair(folder, f"lake{i}", terrain_rows, legacy_problems(terrain_rows, WATER_PROBLEMS, 12, seed=i))
    ds = build_datasets(maps=folder, cache_dir=tmp_path / "c", seed=1, train_steps=60, val_steps=20,
                        max_path_length=40.0)
    grid, _ = load_pair(folder / "lake0.map.scen")
    for stream in (ds.train, ds.val):
        assert len(stream) > 0 and not grid.water[stream.pos[:, 0], stream.pos[:, 1]].any()
        assert not grid.blocked[stream.goal[:, 0], stream.goal[:, 1]].any()
