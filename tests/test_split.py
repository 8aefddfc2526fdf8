"""The held-apart dev / test split of the test maps (jaxnav.evaluation.problems.split_of) and the evaluator's
``--split`` and ``--families`` flags. Cheap: name lists, scenario files read from disk, and a run folder of
untrained weights for the command line's errors."""

from __future__ import annotations

import json
import math
import random
from pathlib import Path

import numpy as np
import pytest
from conftest import untrained_lstm_run

import jaxnav.evaluate as evaluate_cmd
from jaxnav.errors import ConfigError, JaxnavError
from jaxnav.evaluation import problems as probs
from jaxnav.evaluation.solvers import MapCache
from jaxnav.maps.mapio import GridMap, Scenarios, write_map, write_scen

# ---------------------------------------------------------------------------- the rule


def test_split_of_is_the_parity_of_the_sorted_names():
    names = [f"map-{i:02d}" for i in range(9)]
    random.Random(0).shuffle(names)
    dev, test, every = (probs.split_of(names, s) for s in probs.SPLITS[1:] + ("all",))
    assert probs.SPLITS == ("all", "dev", "test")
    assert every == list(range(len(names)))
    assert set(dev).isdisjoint(test) and sorted(dev + test) == every
    assert dev == sorted(dev) and test == sorted(test)  # indices into names, ascending
    ranked = sorted(names)
    assert {names[i] for i in dev} == set(ranked[0::2]) and {names[i] for i in test} == set(ranked[1::2])
    assert len(dev) == 5 and len(test) == 4
    # deterministic, and the parts depend on the set of names only, not on their given order
    assert probs.split_of(names, "test") == test
    reordered = sorted(names, reverse=True)
    assert {reordered[i] for i in probs.split_of(reordered, "test")} == {names[i] for i in test}
    # sorted as strings
    assert probs.split_of(["b-10", "b-9", "b-2"], "dev") == [0, 1]  # b-10 < b-2 < b-9
    assert probs.split_of([], "dev") == [] and probs.split_of(["only"], "test") == []
    with pytest.raises(ConfigError, match="'train' is not one of all, dev, test"):
        probs.split_of(names, "train")


def test_split_families_keeps_order_and_names_an_empty_family():
    families = {"maze-8": [Path(f"/m/maze512-8-{i}.map.scen") for i in (9, 2, 4)],
                "solo": [Path("/d/arena.map.scen")]}
    assert probs.split_families(families, "all") == families
    dev = probs.split_families(families, "dev")
    assert dev == {"maze-8": [Path("/m/maze512-8-9.map.scen"), Path("/m/maze512-8-2.map.scen")],  # given order
                   "solo": [Path("/d/arena.map.scen")]}
    with pytest.raises(JaxnavError, match=r"^family solo: its 1 map\(s\) leave none in the 'test' part"):
        probs.split_families(families, "test")
    assert probs.split_families({"maze-8": families["maze-8"]}, "test") == {"maze-8": [Path("/m/maze512-8-4.map.scen")]}


def test_keep_families():
    families = {"dao": [Path("a")], "maze-8": [Path("b")], "random-25": [Path("c")]}
    assert probs.keep_families(families, None) == families
    assert list(probs.keep_families(families, ("random-25", "dao"))) == ["dao", "random-25"]
    with pytest.raises(ConfigError) as err:
        probs.keep_families(families, ("dao", "maze-9"))
    assert str(err.value) == "unknown family 'maze-9' in --families: the given maps have dao, maze-8, random-25"


# ---------------------------------------------------------------------------- the real benchmark maps


@pytest.fixture(scope="module")
def real_families(movingai) -> dict[str, list[Path]]:
    return probs.discover_families([movingai / "dao", movingai / "maze", movingai / "random"])


def test_split_of_the_movingai_maps(real_families):
    test = probs.split_families(real_families, "test")
    dev = probs.split_families(real_families, "dev")
    names = {f: [probs._map_name_of_file(p) for p in paths] for f, paths in test.items()}
    assert names["maze-8"] == ["maze512-8-3", "maze512-8-6", "maze512-8-8"]
    assert names["random-25"] == ["random512-25-1", "random512-25-5", "random512-25-7"]
    assert (len(real_families["dao"]), len(dev["dao"]), len(test["dao"])) == (102, 51, 51)  # as docs/protocols.md
    for family, paths in real_families.items():
        assert set(dev[family]).isdisjoint(test[family])
        assert sorted(dev[family] + test[family]) == paths


def test_split_all_draws_todays_problems(real_families):
    cache = MapCache()
    for family in ("maze-8", "random-25"):
        scens = cache.scenarios(real_families[family])
        kept = probs.split_of([s.map_name for s in scens], "all")
        same = cache.scenarios(probs.split_families(real_families, "all")[family])
        for rule in (probs.strict_sampling(300), probs.paper_sampling(300)):
            for a, b in ((scens, [scens[i] for i in kept]), (scens, same)):
                today = probs.sample_problems(family, a, rule, 50, 10, seed=0)
                now = probs.sample_problems(family, b, rule, 50, 10, seed=0)
                assert today.keys() == now.keys() and today.map_paths == now.map_paths
                np.testing.assert_array_equal(today.start, now.start)
                np.testing.assert_array_equal(today.goal, now.goal)
        # a part draws its maps among its own maps only
        for split in ("dev", "test"):
            part = cache.scenarios(probs.split_families(real_families, split)[family])
            got = probs.sample_problems(family, part, probs.strict_sampling(300), 5, 2, seed=0)
            assert set(got.map_names) <= {s.map_name for s in part} and len(set(got.map_names)) == 2


# ---------------------------------------------------------------------------- the command line


def _open_scen(name: str, size: int, count: int, seed: int) -> Scenarios:
    rng = np.random.default_rng(seed)
    start, goal = rng.integers(0, size, (count, 2)), rng.integers(0, size, (count, 2))
    keep = np.any(start != goal, axis=1)
    start, goal = start[keep], goal[keep]
    d = np.abs(goal - start)
    optimal = np.abs(d[:, 0] - d[:, 1]) + math.sqrt(2) * d.min(1)
    return Scenarios(map_name=name, height=size, width=size, bucket=(optimal // 4).astype(np.int32),
                     start=start.astype(np.int32), goal=goal.astype(np.int32), optimal=optimal,
                     lines=np.arange(2, len(start) + 2, dtype=np.int32))


@pytest.fixture(scope="module")
def split_maps(tmp_path_factory) -> Path:
    """``maze/`` with three open 12x12 maps of family maze-8, ``solo/`` with one map (family solo)."""
    root = tmp_path_factory.mktemp("splitmaps")
    for folder, name, seed in [("maze", "maze512-8-0", 0), ("maze", "maze512-8-1", 1), ("maze", "maze512-8-2", 2),
                               ("solo", "arena", 3)]:
        write_map(root / folder / f"{name}.map", GridMap(name, np.zeros((12, 12), bool)))
        write_scen(root / folder / f"{name}.map.scen", _open_scen(name, 12, 20, seed))
    return root


@pytest.fixture(scope="module")
def split_run(tmp_path_factory) -> Path:
    """A run folder with one untrained paper LSTM (as the trainer writes it)."""
    return untrained_lstm_run(tmp_path_factory.mktemp("splitrun"), "split-eval")


def _one_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def test_cli_unknown_family(split_run, split_maps, capsys):
    argv = ["--run", str(split_run), "--maps", str(split_maps / "maze"), str(split_maps / "solo")]
    assert evaluate_cmd.main(argv + ["--families", "maze-8,dao"]) == 2
    assert _one_error(capsys) == "error: unknown family 'dao' in --families: the given maps have maze-8, solo"


def test_cli_empty_split_and_bad_split(split_run, split_maps, capsys):
    argv = ["--run", str(split_run), "--maps", str(split_maps / "maze"), str(split_maps / "solo")]
    assert evaluate_cmd.main(argv + ["--split", "test"]) == 2
    assert _one_error(capsys).startswith("error: family solo: its 1 map(s) leave none in the 'test' part")
    assert evaluate_cmd.main(argv + ["--split", "holdout"]) == 2
    assert "'holdout'" in _one_error(capsys)
    assert evaluate_cmd.main(argv + ["--families", ","]) == 2
    assert "--families" in _one_error(capsys)


def test_cli_records_the_split(split_run, split_maps, capsys):
    argv = ["--run", str(split_run), "--maps", str(split_maps / "maze"), str(split_maps / "solo"),
            "--families", "maze-8", "--split", "test", "--agents", "greedy", "--paths-per-map", "3",
            "--time-paths", "0", "--generous-factor", "0", "--no-plots", "--json"]
    assert evaluate_cmd.main(argv) == 0
    capsys.readouterr()
    results = json.loads((split_run / "results.json").read_text())
    assert results["settings"]["split"] == "test"
    family = results["protocols"]["strict"]["families"]
    assert list(family) == ["maze-8"] and family["maze-8"]["maps"] == ["maze512-8-1"]
    assert "the **test** part of the dev / test split" in (split_run / "results.md").read_text()
