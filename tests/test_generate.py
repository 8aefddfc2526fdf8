"""Map generators: reproducible, benchmark-like structure, scenarios with true optimal lengths."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import jaxnav.generate as generate_cmd
from jaxnav.data.cache import CacheWarning
from jaxnav.errors import JaxnavError
from jaxnav.maps import generators
from jaxnav.maps.generators import (
    DEFAULT_SPLITS,
    MapSpec,
    fill_unreachable,
    generate_grid,
    generate_pair,
    largest_region,
    make_scenarios,
    maze_grid,
    maze_lattice_shape,
    random_grid,
    random_obstacles,
    write_pair,
)
from jaxnav.maps.mapio import load_pair, read_map
from jaxnav.testing.maps import bfs_component_count
from jaxnav.testing.paths import astar_python


def rng(seed):
    return np.random.default_rng(seed)


def box_graph(blocked: np.ndarray, corridor: int):
    """Slow reading of a lattice maze: boxes, open segments and a check that every wall
    segment between two boxes is wholly open or wholly closed."""
    pitch = corridor + 1
    height, width = blocked.shape
    rows, cols = maze_lattice_shape(height, width, corridor)
    edges = []
    for i in range(rows):
        r0, r1 = i * pitch + 1, min(i * pitch + 1 + corridor, height)
        for j in range(cols):
            c0, c1 = j * pitch + 1, min(j * pitch + 1 + corridor, width)
            assert not blocked[r0:r1, c0:c1].any(), "a box interior is blocked"
            c = (j + 1) * pitch
            if c < width:
                seg = blocked[r0:r1, c]
                assert seg.all() or not seg.any(), "a vertical wall segment is partly open"
                if not seg.any():
                    edges.append(((i, j), (i, j + 1)))
            r = (i + 1) * pitch
            if r < height:
                seg = blocked[r, c0:c1]
                assert seg.all() or not seg.any(), "a horizontal wall segment is partly open"
                if not seg.any():
                    edges.append(((i, j), (i + 1, j)))
    return rows, cols, edges


@pytest.mark.parametrize("corridor,size", [(1, 23), (2, 40), (4, 64), (8, 70)])
def test_maze_structure(corridor, size):
    blocked = maze_grid(size, size + 3, corridor, rng(corridor))
    pitch = corridor + 1
    assert blocked[0].all() and blocked[:, 0].all()  # top and left outer walls
    assert blocked[::pitch, ::pitch].all()  # every lattice point is a wall
    rows, cols, edges = box_graph(blocked, corridor)  # corridor width and 1-cell walls
    # a spanning tree of the boxes: connected, no loops
    assert len(edges) == rows * cols - 1
    assert bfs_component_count(~blocked) == 1


def test_maze_reproducible_and_seed_dependent():
    a = maze_grid(64, 64, 2, rng(7))
    assert np.array_equal(a, maze_grid(64, 64, 2, rng(7)))
    assert not np.array_equal(a, maze_grid(64, 64, 2, rng(8)))
    spec = MapSpec("maze", 4, 3, size=48)
    assert np.array_equal(generate_grid(spec, 1).blocked, generate_grid(spec, 1).blocked)
    assert not np.array_equal(generate_grid(spec, 1).blocked, generate_grid(spec, 2).blocked)
    assert not np.array_equal(generate_grid(spec, 1).blocked,
                              generate_grid(MapSpec("maze", 4, 4, size=48), 1).blocked)


def _dead_end_share(blocked, corridor):
    rows, cols, edges = box_graph(blocked, corridor)
    degree = np.zeros((rows, cols), int)
    for a, b in edges:
        degree[a] += 1
        degree[b] += 1
    return float((degree == 1).mean())


@pytest.mark.parametrize("corridor", [2, 8])
def test_maze_matches_real_benchmark(movingai, corridor):
    real = read_map(sorted((movingai / "maze").glob(f"maze512-{corridor}-*.map"))[0]).blocked
    ours = maze_grid(512, 512, corridor, rng(0))
    assert abs(real.mean() - ours.mean()) < 2e-4  # free share ~ W / (W + 1), minus the cut-off edge
    assert abs(_dead_end_share(real, corridor) - _dead_end_share(ours, corridor)) < 0.02


def test_random_fill_fraction_and_reproducible():
    for percent in (0, 25, 40):
        obstacles = random_obstacles(50, 60, percent, rng(percent))
        assert obstacles.sum() == 50 * 60 * percent // 100  # exactly, like the benchmark
    a = random_obstacles(64, 64, 25, rng(1))
    assert np.array_equal(a, random_obstacles(64, 64, 25, rng(1)))
    assert not np.array_equal(a, random_obstacles(64, 64, 25, rng(2)))
    with pytest.raises(JaxnavError):
        random_obstacles(8, 8, 100, rng(0))


def test_random_border_is_not_special():
    stack = np.stack([random_obstacles(64, 64, 40, rng(s)) for s in range(40)])
    border = np.concatenate([stack[:, 0, :], stack[:, -1, :], stack[:, :, 0], stack[:, :, -1]], axis=1)
    assert abs(border.mean() - 0.40) < 0.02


def test_fill_unreachable_keeps_one_region():
    obstacles = random_obstacles(40, 40, 40, rng(3))
    filled = fill_unreachable(obstacles)
    assert (filled >= obstacles).all()  # only adds blocked cells
    assert bfs_component_count(~filled) == 1
    # what it keeps is the largest region: no other region of the obstacles map is larger
    kept = int((~filled).sum())
    assert bfs_component_count(~obstacles) > 1
    assert kept == int(largest_region(obstacles).sum())
    grid = random_grid(40, 40, 40, rng(3))
    assert np.array_equal(grid, filled)


def test_largest_region_against_bfs():
    blocked = np.array([[c == "@" for c in row] for row in [
        "..@....",
        "..@.@@.",
        "@@@.@..",
        "...@@..",
        ".@.....",
    ]])
    region = largest_region(blocked)
    # the 4-connected region containing (0, 3) is the large one; the corner (0, 0) region has 4 cells
    assert region[0, 3] and region[4, 0] and region[3, 2]
    assert not region[0, 0] and not region[1, 1] and region.sum() == (~blocked).sum() - 4
    assert bfs_component_count(region) == 1


def test_scenarios_have_true_optimal_lengths():
    blocked = maze_grid(21, 21, 2, rng(5))
    scen = make_scenarios(blocked, "maze21-2-0", rng(6), max_bucket=6, per_bucket=3, per_goal=2)
    assert len(scen) > 10
    assert np.all(np.diff(scen.bucket) >= 0)  # sorted by bucket
    assert np.array_equal(scen.bucket, np.floor(scen.optimal / 4).astype(int))
    assert np.bincount(scen.bucket).max() <= 3 and scen.bucket.max() <= 6
    assert not blocked[scen.start[:, 0], scen.start[:, 1]].any()
    assert not blocked[scen.goal[:, 0], scen.goal[:, 1]].any()
    assert np.all((scen.start != scen.goal).any(axis=1))
    for s, g, length in zip(scen.start, scen.goal, scen.optimal):
        ref, _, _ = astar_python(blocked, s, g)
        assert abs(ref - length) < 1e-9


def test_scenarios_fill_every_reachable_bucket():
    blocked = random_grid(48, 48, 25, rng(9))
    scen = make_scenarios(blocked, "random48-25-0", rng(1), max_bucket=9)
    assert np.array_equal(np.bincount(scen.bucket, minlength=10), np.full(10, 10))
    assert len({tuple(g) for g in scen.goal.tolist()}) >= 10  # problems spread over many goals


def test_generated_pair_written_and_read_back(tmp_path):
    spec = MapSpec("random", 40, 2, size=32)
    grid, scen = generate_pair(spec, 11, max_bucket=5)
    path = write_pair(tmp_path, grid, scen)
    assert path.name == "random32-40-2.map.scen"
    grid2, scen2 = load_pair(path)
    assert grid2.name == "random32-40-2" and np.array_equal(grid2.blocked, grid.blocked)
    assert np.array_equal(scen2.start, scen.start) and np.array_equal(scen2.goal, scen.goal)
    assert np.allclose(scen2.optimal, scen.optimal, rtol=0, atol=1e-8)
    grid3, scen3 = generate_pair(spec, 11, max_bucket=5)
    assert np.array_equal(grid3.blocked, grid.blocked) and np.array_equal(scen3.start, scen.start)


def test_cli_writes_readable_files(tmp_path, capsys):
    rc = generate_cmd.main([str(tmp_path / "out"), "--kind", "maze", "--width", "2", "--size", "30",
                        "--count", "2", "--seed", "4", "--max-bucket", "4"])
    assert rc == 0
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["maze30-2-0.map", "maze30-2-0.map.scen", "maze30-2-1.map", "maze30-2-1.map.scen"]
    grid, scen = load_pair(tmp_path / "out" / "maze30-2-1.map.scen")
    assert grid.blocked.shape == (30, 30) and len(scen) > 0
    assert "maze30-2-1.map.scen" in capsys.readouterr().out


@pytest.mark.parametrize("argv,fragment", [
    (["--kind", "hex"], "--kind"),
    (["--width", "0"], "positive"),
    (["--width", "two"], "positive integer, got 'two'"),
    (["--fill", "100"], "0..99"),
    (["--fill", "-5"], ">= 0"),
    (["--size", "0"], "positive"),
    (["--count", "x"], "positive integer, got 'x'"),
    (["--seed", "-1"], ">= 0"),
    (["--max-bucket", "1.5"], "got '1.5'"),
    (["--size", "3", "--width", "4"], "too small"),
])
def test_cli_bad_values(tmp_path, capsys, argv, fragment):
    assert generate_cmd.main([str(tmp_path / "o")] + argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and fragment in err


def test_cli_out_dir_is_a_file(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    assert generate_cmd.main([str(tmp_path / "f")]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_default_split_plan():
    names = {split: [s.name for s in specs] for split, specs in DEFAULT_SPLITS.items()}
    assert len(names["train"]) == 5 and len(names["val"]) == 3
    all_names = [n for ns in names.values() for n in ns]
    assert len(set(all_names)) == len(all_names)  # no map (hence no seed) shared between splits
    cats = {split: {(s.kind, s.param) for s in specs} for split, specs in DEFAULT_SPLITS.items()}
    assert cats["train"] == {("maze", 4), ("maze", 2), ("random", 25), ("random", 40)}
    assert cats["val"] <= cats["train"]
    assert cats["test"] == {("maze", 8), ("random", 25)}
    assert all(s.size == 512 for specs in DEFAULT_SPLITS.values() for s in specs)


def test_default_maps_generated_once_and_checked(tmp_path, monkeypatch):
    small = {"train": (MapSpec("maze", 2, 0, size=24), MapSpec("random", 25, 0, size=24)),
             "val": (MapSpec("maze", 4, 0, size=24),)}
    monkeypatch.setattr(generators, "DEFAULT_SPLITS", small)
    out = generators.default_maps(tmp_path, splits=("train",))
    assert [p.name for p in out["train"]] == ["maze24-2-0.map.scen", "random24-25-0.map.scen"]
    first = out["train"][1].read_bytes()
    stamp = out["train"][0].stat().st_mtime_ns
    again = generators.default_maps(tmp_path, splits=("train", "val"))  # train reused, val made
    assert again["train"] == out["train"] and again["train"][0].stat().st_mtime_ns == stamp
    assert again["val"][0].exists()
    # a changed file is detected, reported on one line and regenerated identically
    out["train"][1].write_bytes(first[:-20])
    with pytest.warns(CacheWarning, match="checksum"):
        third = generators.default_maps(tmp_path, splits=("train",))
    assert third["train"][1].read_bytes() == first
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        generators.default_maps(tmp_path, splits=("train",))  # and now it is clean again
    with pytest.raises(Exception, match="unknown split"):
        generators.default_maps(tmp_path, splits=("bogus",))
