"""The evaluator: families, sampling, the Wilson interval, the report, the command line.

Tiny fixtures throughout: synthetic scenario arrays for the sampling rules, 16x16 maps
written to a temporary folder, and a run folder holding untrained parameters written with
:mod:`jaxnav.training.trainer`'s own functions (evaluation does not care how the weights were made).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import untrained_lstm_run

import jaxnav
import jaxnav.evaluate as evaluate_cmd
from jaxnav.agents.registry import Agent
from jaxnav.errors import InputError, JaxnavError
from jaxnav.evaluation import experiments as ev
from jaxnav.evaluation import problems as probs
from jaxnav.evaluation import report, solvers
from jaxnav.maps.mapio import GridMap, Scenarios, write_map, write_scen
from jaxnav.reporting.stats import JSON_AGENT_KEYS, outcome_stats, wilson_interval
from jaxnav.sim.policy import Policy

# ---------------------------------------------------------------------------- fixtures


def synthetic_scen(name: str, n: int, seed: int = 0, size: int = 64) -> Scenarios:
    """``n`` problems with optimal lengths 0.5 .. 350 in file order (no map behind them)."""
    rng = np.random.default_rng(seed)
    return Scenarios(
        map_name=name, height=size, width=size,
        bucket=np.arange(n, dtype=np.int32) // 10,
        start=rng.integers(0, size, (n, 2)).astype(np.int32),
        goal=rng.integers(0, size, (n, 2)).astype(np.int32),
        optimal=np.linspace(0.5, 350.0, n),
        lines=np.arange(2, n + 2, dtype=np.int32),
        path=f"/nowhere/{name}.map.scen",
    )


def open_problems(blocked: np.ndarray, name: str, count: int, seed: int) -> Scenarios:
    """Problems between free cells of an obstacle-free map (optimal = octile distance)."""
    rng = np.random.default_rng(seed)
    free = np.argwhere(~blocked)
    pick = rng.integers(0, len(free), (count, 2))
    start, goal = free[pick[:, 0]], free[pick[:, 1]]
    keep = np.any(start != goal, axis=1)
    start, goal = start[keep], goal[keep]
    d = np.abs(goal - start)
    optimal = np.abs(d[:, 0] - d[:, 1]) + math.sqrt(2) * d.min(1)
    n = len(start)
    return Scenarios(map_name=name, height=blocked.shape[0], width=blocked.shape[1],
                     bucket=(optimal // 4).astype(np.int32), start=start.astype(np.int32),
                     goal=goal.astype(np.int32), optimal=optimal, lines=np.arange(2, n + 2, dtype=np.int32))


@pytest.fixture(scope="module")
def tiny_maps(tmp_path_factory) -> Path:
    """A folder ``tiny`` with two open 16x16 maps (one with a border wall) and their problems."""
    folder = tmp_path_factory.mktemp("maps") / "tiny"
    for i in range(2):
        blocked = np.zeros((16, 16), bool)
        if i == 1:
            blocked[0, :] = blocked[-1, :] = True
        grid = GridMap(f"open16-{i}", blocked)
        write_map(folder / f"{grid.name}.map", grid)
        write_scen(folder / f"{grid.name}.map.scen", open_problems(blocked, grid.name, 40, seed=i))
    return folder


def greedy_policy() -> Policy:
    """Memoryless: the move closest in angle to the goal direction (optimal on an open map)."""
    angles = jnp.arange(8) * (jnp.pi / 4)

    def apply(params, carry, obs, key):
        return carry, params["gain"] * jnp.cos(obs[8] - angles)

    return Policy("greedy", lambda: (), apply)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A run folder as :mod:`jaxnav.training.trainer` writes it, with one untrained paper LSTM."""
    run = untrained_lstm_run(tmp_path_factory.mktemp("run"), "tiny-eval")
    lines = [{"epoch": e, "models": {"lstm": {"train_loss": 2.0 / e, "train_accuracy": 0.5, "val_loss": 2.1 / e,
                                              "val_accuracy": 0.4, "seconds": float(e)}}} for e in (1, 2)]
    (run / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    return run


# ---------------------------------------------------------------------------- families


@pytest.mark.parametrize("name, folder, family", [
    ("maze512-8-3", "maze", "maze-8"),
    ("maze512-2-0", "whatever", "maze-2"),
    ("random512-25-10", "random", "random-25"),
    ("random512-40-7", "random", "random-40"),
    ("arena2", "dao", "dao"),
    ("maze512-8", "maze", "maze"),  # no index: not a benchmark maze name
    ("mymaze512-8-1", "mine", "mine"),
])
def test_family_of(name, folder, family):
    assert probs.family_of(name, folder) == family


def test_discover_families_groups_by_name_then_folder(tmp_path):
    for sub, names in {"maze": ["maze512-8-0", "maze512-8-1", "maze512-4-0"], "dao": ["arena", "den101d"]}.items():
        for name in names:
            (tmp_path / sub).mkdir(exist_ok=True)
            (tmp_path / sub / f"{name}.map.scen").write_text("version 1\n")
    fams = probs.discover_families([tmp_path / "maze", tmp_path / "dao"])
    assert list(fams) == ["dao", "maze-4", "maze-8"]
    assert [p.name for p in fams["maze-8"]] == ["maze512-8-0.map.scen", "maze512-8-1.map.scen"]
    one = probs.discover_families([tmp_path / "dao" / "arena.map.scen"])
    assert list(one) == ["dao"]


def test_any_folder_of_pairs_is_a_family(legacy_maps, tmp_path):
    """Each folder a file sits in names its family, also under a folder given whole; benchmark names still group."""
    fams = probs.discover_families([legacy_maps])
    assert {f: [p.name for p in paths] for f, paths in fams.items()} == {
        "bgmaps": ["AR0000SR.map.scen"], "wc3maps512": ["lakeside.map.scen"]}
    (legacy_maps / "maze").mkdir()
    (legacy_maps / "maze" / "maze512-8-0.map.scen").write_text("version 1\n")
    assert list(probs.discover_families([legacy_maps])) == ["bgmaps", "maze-8", "wc3maps512"]


def test_folder_without_scenarios_is_a_clear_error(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no maps here")
    with pytest.raises(JaxnavError, match="no .map.scen"):
        probs.discover_families([tmp_path / "empty"])
    with pytest.raises(JaxnavError, match="no such folder"):
        probs.discover_families([tmp_path / "missing"])


# ---------------------------------------------------------------------------- sampling


@pytest.fixture(scope="module")
def scens() -> list[Scenarios]:
    return [synthetic_scen(f"m{i}", 600, seed=i) for i in range(12)] + [synthetic_scen("short", 3, seed=99)]


def test_eligible_rules():
    s = synthetic_scen("a", 600)
    s.optimal[5] = 0.0
    strict = probs.eligible(s, probs.strict_sampling(100))
    assert not strict[5]
    np.testing.assert_array_equal(strict & (s.optimal > 0), (s.optimal > 0) & (s.optimal <= 100))
    paper = probs.eligible(s, probs.paper_sampling(300))
    idx = np.flatnonzero(paper)
    assert idx.max() < 400  # the first 400 problems (file lines 2..401) only
    assert np.all((s.optimal[idx] >= 10) & (s.optimal[idx] <= 300))
    expected = np.flatnonzero((np.arange(600) < 400) & (s.optimal >= 10) & (s.optimal <= 300))
    np.testing.assert_array_equal(idx, expected)


def test_sampling_same_seed_same_problems(scens):
    a = probs.sample_problems("fam", scens, probs.strict_sampling(300), 5, 10, seed=3)
    b = probs.sample_problems("fam", scens, probs.strict_sampling(300), 5, 10, seed=3)
    c = probs.sample_problems("fam", scens, probs.strict_sampling(300), 5, 10, seed=4)
    assert a.keys() == b.keys()
    np.testing.assert_array_equal(a.start, b.start)
    assert a.keys() != c.keys()
    assert len(a) == 50 and len(set(a.map_names)) == 10
    assert "short" not in a.map_names  # maps with enough eligible problems come first
    for m in range(len(a.map_names)):
        assert np.sum(a.map_index == m) == 5
    assert np.all(a.optimal <= 300) and np.all(a.optimal > 0)
    assert len(set(a.keys())) == 50  # without replacement


def test_sampling_length_filter_and_paper_rule(scens):
    short = probs.sample_problems("fam", scens, probs.strict_sampling(40), 5, 10, seed=0)
    assert np.all(short.optimal <= 40)
    paper = probs.sample_problems("fam", scens, probs.paper_sampling(300), 5, 10, seed=0)
    assert np.all(paper.line <= 401) and np.all(paper.optimal >= 10) and np.all(paper.optimal <= 300)
    with pytest.raises(JaxnavError, match="no problem"):
        probs.sample_problems("fam", scens, probs.paper_sampling(5), 5, 10, seed=0)  # 10 <= L <= 5: none


def test_sampling_tops_up_from_maps_with_few_problems(scens):
    few = [synthetic_scen("x", 600), synthetic_scen("y", 3, seed=1)]
    got = probs.sample_problems("fam", few, probs.strict_sampling(400), 5, 10, seed=0)
    assert sorted(set(got.map_names)) == ["x", "y"]
    assert len(got) == 5 + 3


def test_nested_curve_sampling(scens):
    limits = [25.0, 100.0, 300.0]
    problems, index = probs.sample_nested("fam", scens[:3], probs.strict_sampling(300), limits, 40, seed=1)
    for limit in limits:
        idx = index[limit]
        eligible = sum(int(probs.eligible(s, probs.strict_sampling(limit)).sum()) for s in scens[:3])
        assert idx.size == min(40, eligible)
        assert len(set(idx.tolist())) == idx.size
        assert np.all(problems.optimal[idx] <= limit)
    again, index2 = probs.sample_nested("fam", scens[:3], probs.strict_sampling(300), limits, 40, seed=1)
    assert again.keys() == problems.keys()
    assert all(np.array_equal(index[k], index2[k]) for k in limits)


# ---------------------------------------------------------------------------- statistics


def _wilson_by_bisection(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The score interval as the set of p where |k/n - p| <= z sqrt(p(1-p)/n), by bisection."""
    phat = k / n

    def inside(p):
        return abs(phat - p) <= z * math.sqrt(p * (1 - p) / n)

    def edge(lo, hi):  # inside(lo) != inside(hi)
        for _ in range(200):
            mid = (lo + hi) / 2
            if inside(mid) == inside(lo):
                lo = mid
            else:
                hi = mid
        return (lo + hi) / 2

    low = 0.0 if k == 0 else edge(phat, 0.0)
    high = 1.0 if k == n else edge(phat, 1.0)
    return low, high


def test_wilson_known_values():
    # Published values (e.g. Newcombe 1998; Brown, Cai & DasGupta 2001).
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    for k, n in [(34, 50), (13, 50), (41, 50), (1, 3), (999, 1000)]:
        assert wilson_interval(k, n) == pytest.approx(_wilson_by_bisection(k, n), abs=1e-9)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_summarize_averages_over_the_chosen_problems():
    success = np.array([True, False, True, False])
    st = outcome_stats("lstm", success, [False, True, False, False], [False, False, False, True],
                   [10.0, 99.0, 20.0, 77.0], [11.0, 50.0, 21.0, 60.0], 1e-3, 1e-5, average_over=success,
                   averaged_over="solved")
    assert (st.successes, st.collisions, st.timeouts, st.paths) == (2, 1, 1, 4)
    assert st.mean_length == 15.0 and st.mean_expanded == 16.0
    entry = st.json_entry()
    assert tuple(entry) == JSON_AGENT_KEYS
    assert entry["success_low"] == pytest.approx(wilson_interval(2, 4)[0])


# ---------------------------------------------------------------------------- running


def test_family_table_on_open_maps(tiny_maps):
    """A greedy agent on obstacle-free maps solves every problem along an optimal path, so
    its averages equal A*'s and the scenario file's; the paper rule's A* averages are over
    the agent's solved problems."""
    families = probs.discover_families([tiny_maps])
    agents = {"greedy": Agent("greedy", greedy_policy(), {"gain": jnp.float32(1.0)})}
    settings = ev.EvalSettings(paths_per_map=6, maps_per_family=2, max_length=300, time_paths=2, timing_batch=32)
    [res] = ev.evaluate_protocol(ev.protocol_spec("strict"), families, agents, settings, solvers.BankCache(solvers.MapCache()))
    assert len(res.problems) == 12
    greedy, astar = res.stats["greedy"], res.stats["astar"]
    assert greedy.successes == 12 and astar.successes == 12
    assert greedy.mean_length == pytest.approx(res.problems.optimal.mean(), rel=1e-5)
    assert astar.mean_length == pytest.approx(res.problems.optimal.mean(), rel=1e-9)
    steps = np.abs(res.problems.goal - res.problems.start).max(1)
    assert greedy.mean_expanded == pytest.approx(steps.mean())
    assert greedy.seconds_per_path > 0 and greedy.seconds_per_path_batched > 0
    cells = res.outcomes["greedy"].cells
    assert all(tuple(c[0]) == tuple(s) and tuple(c[-1]) == tuple(g)
               for c, s, g in zip(cells, res.problems.start, res.problems.goal))

    # A policy that always goes east fails most problems; the paper protocol averages over successes.
    east = {"east": Agent("east", Policy("east", lambda: (), lambda p, c, o, k: (c, jnp.eye(8)[0])), {})}
    [paper] = ev.evaluate_protocol(ev.protocol_spec("paper"), families, east, settings, solvers.BankCache(solvers.MapCache()),
                                   timing=False)
    out = paper.outcomes["east"]
    assert 0 < out.success.sum() < len(out.success)
    assert out.success.sum() + out.collision.sum() + out.timeout.sum() == len(out.success)
    assert paper.stats["east"].averaged_paths == int(out.success.sum())
    assert paper.stats["east"].mean_length == pytest.approx(out.length[out.success].mean())
    on_solved = paper.astar_on_solved["east"]
    assert on_solved.mean_length == pytest.approx(paper.outcomes["astar"].length[out.success].mean())


def east_policy() -> Policy:
    """Always prefers east, then south-east, ... (fixed logits): fails most problems."""
    return Policy("east", lambda: (), lambda p, c, o, k: (c, -jnp.arange(8, dtype=jnp.float32)))


def test_protocol_pieces(tiny_maps):
    families = probs.discover_families([tiny_maps])
    agents = {"east": Agent("east", east_policy(), {})}
    settings = ev.EvalSettings(paths_per_map=5, maps_per_family=2, piece_paths=30, time_paths=0)
    labels = [label for label, _, _ in ev.piece_variants(300)]
    assert len(labels) == len(set(labels)) == 12
    wanted = {"strict", "strict + plain argmax", "strict + goal radius 1", "paper", "paper with legal-move masking"}
    variants = [v for v in ev.piece_variants(300) if v[0] in wanted]  # a subset: each variant compiles anew
    cache = solvers.MapCache()
    rows = ev.protocol_pieces(families, {"tiny": (0, 1)}, agents, settings, solvers.BankCache(cache), variants)
    stats = {r["variant"]: r["stats"] for r in rows}
    assert list(stats) == [v[0] for v in variants]
    assert stats["strict"].paths == 30 and stats["paper"].paths == stats["paper with legal-move masking"].paths > 0
    # masking never collides; plain argmax walks into walls
    assert stats["strict"].collisions == 0 and stats["strict + plain argmax"].collisions > 0
    assert stats["paper"].collisions > 0 and stats["paper with legal-move masking"].collisions == 0
    # a goal radius of 1 only adds successes on the same problems
    assert stats["strict + goal radius 1"].successes >= stats["strict"].successes
    md = report.pieces_markdown(rows, settings)
    assert md.count("| tiny | east |") == len(variants) + 2  # + the direction rows of strict and paper
    # always east under argmax: only goals towards the east can be reached
    directions = next(r["directions"] for r in rows if r["variant"] == "paper")
    assert directions[0][0] > 0 and sum(k for k, _ in directions[2:7]) == 0
    assert sum(n for _, n in directions) == stats["paper"].paths


def test_direction_breakdown():
    goals = np.array([[5, 9], [9, 9], [9, 5], [9, 1], [5, 1], [1, 1], [1, 5], [1, 9], [4, 1], [6, 1]])
    problems = probs.Problems("f", ("p",), ("m",), np.zeros(10, np.int32), np.full((10, 2), 5, np.int32),
                           goals.astype(np.int32), np.ones(10), np.arange(10, dtype=np.int32))
    success = np.array([1, 1, 1, 1, 0, 1, 1, 1, 1, 0], bool)
    got = ev.direction_breakdown(problems, success)
    assert got == [[1, 1], [1, 1], [1, 1], [1, 1], [1, 3], [1, 1], [1, 1], [1, 1]]  # W: angles near +pi and -pi


# ---------------------------------------------------------------------------- command line


def test_cli_json_schema_and_report(tiny_maps, tiny_run, capsys):
    argv = ["--run", str(tiny_run), "--maps", str(tiny_maps), "--paths-per-map", "4", "--maps-per-family", "2",
            "--seed", "1", "--protocol", "both", "--curves", "--curve-lengths", "5,10,20", "--curve-paths", "30",
            "--time-paths", "0", "--agents", "lstm,greedy,bug2,lrta,dstar-lite", "--json"]
    names = {"astar", "lstm", "greedy", "bug2", "lrta", "dstar-lite"}
    assert evaluate_cmd.main(argv) == 0
    out = capsys.readouterr().out.strip().splitlines()
    both = json.loads(out[-1])
    assert set(both) == {"protocols"} and set(both["protocols"]) == {"strict", "paper"}
    for name, obj in both["protocols"].items():
        assert set(obj) == {"protocol", "families"} and obj["protocol"] == name
        assert set(obj["families"]) == {"tiny"}
        agents = obj["families"]["tiny"]
        assert set(agents) == names
        for entry in agents.values():
            assert tuple(entry) == JSON_AGENT_KEYS
            assert entry["paths"] == 8
            assert 0 <= entry["success_low"] <= entry["success_rate"] <= entry["success_high"] <= 1
        assert agents["astar"]["success_rate"] == 1.0
    results = json.loads((tiny_run / "results.json").read_text())
    assert set(results["protocols"]) == {"strict", "paper"}
    for name, proto in results["protocols"].items():
        rows = proto["families"]["tiny"]["agents"]
        assert set(rows) == names
        for agent, row in rows.items():
            if row["successes"] and name == "strict":  # (paper: goal radius 1, corner cutting: can beat A*)
                assert row["solved_length_ratio_mean"] >= 1 - 1e-6 and row["solved_length_ratio_median"] >= 1 - 1e-6
                assert row["solved_length_mean"] > 0
            if agent != "astar":
                assert row["seconds_per_step"] is None or row["seconds_per_step"] > 0
                assert row["memory_bytes"] is not None
            if name == "strict" and agent != "astar":  # the generous budget never solves fewer problems
                assert row["generous_factor"] == 10 and row["generous_successes"] >= row["successes"]
            else:
                assert row["generous_successes"] is None
        assert rows["astar"]["solved_length_ratio_mean"] == pytest.approx(1.0)
        assert rows["dstar-lite"]["memory_bytes"] > rows["lrta"]["memory_bytes"] > rows["greedy"]["memory_bytes"] == 0
    assert results["protocols"]["paper"]["simulator"]["cut_corners"] is True
    md = (tiny_run / "results.md").read_text()
    assert "### Protocol `strict`" in md and "### Protocol `paper`" in md
    assert "Success @10x" in md and "Ratio to A* on solved (mean / median)" in md and "Memory per agent" in md
    for agent in ("greedy", "bug2", "lrta", "dstar-lite"):
        assert sum(line.startswith(f"| {agent} | ") for line in md.splitlines()) == 2, agent  # one per protocol
    assert md.count("move rule") >= 4  # stated on every table
    eval_dir = tiny_run / "eval"
    for name in ("curves-strict.csv", "curves-strict.png", "curves-paper.png", "examples-strict-tiny.png",
                 "training.png"):
        assert (eval_dir / name).is_file(), name
    csv = (eval_dir / "curves-strict.csv").read_text().splitlines()
    assert csv[0].startswith("protocol,family,agent,max_length") and csv[0].endswith("solved_length_ratio_median")
    assert {line.split(",")[3] for line in csv[1:]} == {"5", "10", "20"}
    assert {line.split(",")[2] for line in csv[1:]} == names - {"astar"}

    # a single protocol keeps the exact issue-5 shape
    assert evaluate_cmd.main(argv[:argv.index("--protocol")] + ["--protocol", "paper", "--time-paths", "0", "--no-plots",
                                                      "--json"]) == 0  # same shapes as above: compiled already
    single = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(single) == {"protocol", "families"} and single["protocol"] == "paper"


def test_cli_safe_moves_twins(tiny_maps, tiny_run, capsys):
    """``--safe-moves both``: the run's model beside its safe twin (same weights), ``--agents lstm`` naming both;
    under the paper's rules the twin never collides; ``on`` renames, ``off`` keeps the untrained model as it is."""
    argv = ["--run", str(tiny_run), "--maps", str(tiny_maps), "--paths-per-map", "20", "--maps-per-family", "2",
            "--seed", "2", "--protocol", "paper", "--time-paths", "0", "--no-plots", "--agents", "lstm", "--json"]
    assert evaluate_cmd.main(argv + ["--safe-moves", "both"]) == 0
    agents = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["families"]["tiny"]
    assert set(agents) == {"astar", "lstm", "lstm-safe"}
    assert agents["lstm-safe"]["collisions"] == 0 and agents["lstm"]["collisions"] > 0  # border walls: untrained
    assert evaluate_cmd.main(argv + ["--safe-moves", "on"]) == 0
    on = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["families"]["tiny"]
    assert set(on) == {"astar", "lstm-safe"} and on["lstm-safe"] == agents["lstm-safe"]
    assert evaluate_cmd.main(argv + ["--safe-moves", "off"]) == 0
    off = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["families"]["tiny"]
    assert set(off) == {"astar", "lstm"} and off["lstm"] == agents["lstm"]


def test_with_safety_bad_mode(tiny_run):
    run, models = ev.load_agents(tiny_run)
    with pytest.raises(JaxnavError, match="safety mode 'maybe'"):
        ev.with_safety(run, models, "maybe")
    assert ev.with_safety(run, models) == models
    assert ev.with_safety_names(None, models) is None


def test_cli_bad_run_folder(tmp_path, tiny_maps, capsys):
    assert evaluate_cmd.main(["--run", str(tmp_path / "nope"), "--maps", str(tiny_maps)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "no such run folder" in err[0]
    (tmp_path / "notarun").mkdir()
    assert evaluate_cmd.main(["--run", str(tmp_path / "notarun"), "--maps", str(tiny_maps)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a run folder" in err[0]


def test_cli_maps_without_scenarios(tmp_path, tiny_run, capsys):
    (tmp_path / "empty").mkdir()
    assert evaluate_cmd.main(["--run", str(tiny_run), "--maps", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no .map.scen" in err[0]


@pytest.mark.parametrize("flag, value", [("--paths-per-map", "0"), ("--max-length", "-3"), ("--seed", "x"),
                                         ("--protocol", "fast"), ("--curve-lengths", "10,abc"),
                                         ("--safe-moves", "maybe")])
def test_cli_bad_values(tiny_run, flag, value, capsys):
    assert evaluate_cmd.main(["--run", str(tiny_run), flag, value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and value.split(",")[-1] in err[0]


def test_cli_unknown_agent(tiny_run, tiny_maps, capsys):
    assert evaluate_cmd.main(["--run", str(tiny_run), "--maps", str(tiny_maps), "--agents", "lstm,dijkstra"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "'dijkstra'" in err[0] and "dstar-lite" in err[0]


def test_select_agents():
    models = {"lstm": Agent("lstm", east_policy(), {"w": 1}), "mlp": Agent("mlp", east_policy(), {"w": 2})}
    default = ev.select_agents(models)
    assert list(default) == ["lstm", "mlp", "greedy", "bug2", "lrta", "dstar-lite"]
    assert default["lstm"] is models["lstm"] and default["bug2"] == Agent("bug2") and default["bug2"].on_host
    chosen = ev.select_agents(models, ["astar", "replan-astar", "mlp"])
    assert list(chosen) == ["replan-astar", "mlp"] and chosen["replan-astar"].on_host and not chosen["mlp"].on_host
    assert list(ev.models_only(chosen)) == ["mlp"]
    with pytest.raises(JaxnavError, match="unknown agent 'gpt'"):
        ev.select_agents(models, ["gpt"])


def test_solved_length_ratio_by_hand():
    from jaxnav.reporting.stats import solved_length_stats

    success = [True, False, True, True, True]
    length = [12.0, 99.0, 10.0, 30.0, 7.0]
    astar = [10.0, 50.0, 10.0, 20.0, math.inf]  # the last has no reference: out of the ratio, not of the length
    mean_len, median_len, mean_ratio, median_ratio = solved_length_stats(success, length, astar)
    assert mean_len == pytest.approx((12 + 10 + 30 + 7) / 4) and median_len == pytest.approx(11.0)
    assert mean_ratio == pytest.approx((1.2 + 1.0 + 1.5) / 3) and median_ratio == pytest.approx(1.2)
    assert all(math.isnan(x) for x in solved_length_stats([False, False], [1.0, 2.0], [1.0, 1.0]))
    st = outcome_stats("x", success, [False] * 5, [False] * 5, length, length, 1.0, reference_length=astar,
                       generous=[True] * 5, generous_factor=10.0)
    assert st.solved_ratio_median == pytest.approx(1.2) and st.generous_rate == 1.0
    assert st.full_entry()["solved_length_ratio_mean"] == pytest.approx(mean_ratio)


def test_planners_through_the_harness_equal_run_problems(tiny_maps):
    """The harness's planner outcomes are run_problems' on the same problems and budgets, and their pictures'
    cells are recorded on the lead agent's picked problems only."""
    from jaxnav.planning.online import run_problems

    families = probs.discover_families([tiny_maps])
    agents = {"lrta": Agent("lrta"), "dstar-lite": Agent("dstar-lite")}
    settings = ev.EvalSettings(paths_per_map=6, maps_per_family=2, max_length=300, time_paths=1, timing_batch=8)
    cache = solvers.MapCache()
    for protocol in ("strict", "paper"):
        spec = ev.protocol_spec(protocol)
        [res] = ev.evaluate_protocol(spec, families, agents, settings, solvers.BankCache(cache))
        p = res.problems
        grids = cache.grids(p)
        steps = solvers.astar_steps(p, grids) if protocol == "paper" else solvers.run_astar(p, grids, spec.astar)[1]
        for name in agents:
            direct = run_problems(name, grids, p.map_index, p.start, p.goal, steps, spec.protocol)
            out = res.outcomes[name]
            np.testing.assert_array_equal(out.success, direct.success)
            np.testing.assert_array_equal(out.timeout, direct.timeout)
            np.testing.assert_array_equal(out.effort, direct.steps)
            np.testing.assert_allclose(out.length, direct.length, rtol=1e-6)
            assert res.stats[name].successes == int(direct.success.sum())
            drawn = [i for i, c in enumerate(out.walks()) if c is not None]
            assert drawn == ev.example_rows(res.outcomes[res.lead])
            for i in drawn:
                assert tuple(out.walk(i)[0]) == tuple(p.start[i])
            if protocol == "strict":
                assert out.generous is not None and (out.generous >= out.success).all()
        examples = ev.pick_examples(res, res.lead, grids)
        assert examples and all(len(e.others) == 1 for e in examples)


def test_one_outcome_from_the_rollout_the_planners_the_front_door_and_the_evaluation(tiny_maps):
    """The device rollout, a host planner (directly and through ``jaxnav.rollout``), A* and every agent of the
    evaluation give the one Outcome, whose success / collision / timeout partition the problems, a planner's
    give-up among its timeouts."""
    import jaxnav
    from jaxnav.planning.online import run_planner
    from jaxnav.sim.outcome import Outcome
    from jaxnav.sim.rollout import rollout

    def partition(out):
        assert isinstance(out, Outcome), type(out)
        total = out.success.astype(int) + out.collision + out.timeout
        np.testing.assert_array_equal(total, np.ones(len(out.success), int))
        assert not (out.gave_up & ~out.timeout).any()

    grid = np.zeros((5, 10), bool)
    grid[1:4, 6:9] = True
    grid[2, 7] = False  # (2, 7): a free cell sealed in a box
    sealed = run_planner("dstar-lite", grid, [(3, 0), (0, 0)], [(2, 7), (4, 9)], [400, 400], record_cells=True)
    partition(sealed)
    assert sealed.gave_up[0] and sealed.timeout[0] and sealed.success[1] and not sealed.gave_up[1]
    probs_ = jaxnav.problems(grid, [(3, 0), (0, 0)], [(4, 9), (4, 5)])
    front = [jaxnav.rollout(name, probs_) for name in ("greedy", "dstar-lite")]
    device = rollout(greedy_policy(), {"gain": jnp.float32(1.0)}, probs_.bank, probs_.batch, jaxnav.Protocol.strict(),
                     record_cells=True)
    for out in (*front, device):
        partition(out)
        assert out.walk(0)[0].tolist() == [3, 0] and out.walk(1).shape == (int(out.steps[1]) + 1, 2)
    assert jaxnav.Outcome is Outcome and device.agent == "greedy"
    families = probs.discover_families([tiny_maps])
    agents = {"greedy-device": Agent("greedy-device", greedy_policy(), {"gain": jnp.float32(1.0)}),
              "dstar-lite": Agent("dstar-lite")}
    settings = ev.EvalSettings(paths_per_map=4, maps_per_family=2, max_length=300, time_paths=1, timing_batch=8)
    [res] = ev.evaluate_protocol(ev.protocol_spec("strict"), families, agents, settings,
                                 solvers.BankCache(solvers.MapCache()))
    assert set(res.outcomes) == {"astar", *agents}
    for name, out in res.outcomes.items():
        partition(out)
        assert out.agent == name and len(out.success) == len(res.problems)
        assert out.take(slice(0, 2)).success.tolist() == out.success[:2].tolist()
    assert res.outcomes["dstar-lite"].seconds_per_step > 0 and res.outcomes["greedy-device"].memory_bytes >= 0


def test_planner_curves_use_fewer_problems(tiny_maps):
    families = probs.discover_families([tiny_maps])
    agents = {"lstm_like": Agent("lstm_like", greedy_policy(), {"gain": jnp.float32(1.0)}), "greedy": Agent("greedy")}
    settings = ev.EvalSettings(curve_lengths=(5.0, 20.0), curve_paths=30, planner_curve_paths=4)
    points, timings = ev.success_curves(ev.protocol_spec("strict"), families, {"tiny": (0, 1)}, agents, settings,
                                        solvers.BankCache(solvers.MapCache()))
    by = {(p.agent, p.max_length): p for p in points}
    assert by[("greedy", 20.0)].paths == 4 and by[("lstm_like", 20.0)].paths == 30
    assert by[("greedy", 20.0)].successes == 4  # open maps: greedy reaches every goal
    assert by[("greedy", 20.0)].solved_ratio_median == pytest.approx(1.0)
    assert [t["agent"] for t in timings] == ["lstm_like", "greedy"] and timings[1]["problems"] <= 8


def test_quick_evaluate_after_training(tiny_maps, tiny_run):
    text = ev.quick_evaluate(tiny_run, maps=[tiny_maps])
    assert "tiny (10 problems): astar 100%" in text and "lstm" in text


def test_training_maps_are_left_out(tmp_path, tiny_maps):
    families = probs.discover_families([tiny_maps])
    trained = {(tiny_maps / "open16-0.map.scen").resolve()}
    kept, dropped = ev.drop_training_maps(families, trained)
    assert [p.name for p in kept["tiny"]] == ["open16-1.map.scen"] and [p.name for p in dropped] == ["open16-0.map.scen"]
    kept, _ = ev.drop_training_maps(families, {p.resolve() for p in families["tiny"]})
    assert kept == {}


# ---------------------------------------------------------------------------- the earlier release, water


def test_water_problems_left_out_of_sampling(legacy_maps):
    """The simulator models land only: a file's problems on water are left out before sampling (and counted);
    the paper rule's "first lines" stay positions in the file."""
    cache = solvers.MapCache()
    path = legacy_maps / "wc3maps512" / "lakeside.map.scen"
    [scen] = cache.scenarios([path])
    grid = cache.grid(path)
    assert len(scen) == 24 and cache.left_out([path]) == 3
    assert not grid.on_water(scen.start).any() and not grid.on_water(scen.goal).any()
    assert not grid.blocked[scen.start[:, 0], scen.start[:, 1]].any()  # every problem left runs on the simulator's map
    assert cache.left_out([legacy_maps / "bgmaps" / "AR0000SR.map.scen"]) == 0
    # with the 3 water problems first in the file, its first 5 lines hold 2 land problems, not 5
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:1] + lines[-3:] + lines[1:-3]) + "\n")
    [moved] = solvers.MapCache().scenarios([path])
    assert moved.positions()[:2].tolist() == [3, 4] and moved.lines[:2].tolist() == [5, 6]
    assert probs.eligible(moved, probs.SamplingRule(max_length=300.0, first_lines=5)).tolist() == [True] * 2 + [False] * 22


def test_cli_earlier_release_folder(legacy_maps, tiny_run, capsys):
    """``evaluate --maps`` on a folder of the earlier release's pairs: both families run, and the problems on
    water are left out and counted on the command line, in results.md and in results.json."""
    argv = ["--run", str(tiny_run), "--maps", str(legacy_maps), "--agents", "greedy", "--paths-per-map", "6",
            "--maps-per-family", "1", "--time-paths", "0", "--generous-factor", "0", "--no-plots", "--json"]
    assert evaluate_cmd.main(argv) == 0
    out, err = capsys.readouterr()
    note = "left out 3 problems that start or end on water (terrain the simulator does not model): wc3maps512 3"
    assert f"note: {note}" in err
    summary = json.loads(out.strip().splitlines()[-1])
    assert set(summary["families"]) == {"bgmaps", "wc3maps512"}
    for family in ("bgmaps", "wc3maps512"):
        assert summary["families"][family]["astar"]["paths"] == 6
        assert summary["families"][family]["astar"]["success_rate"] == 1.0
    results = json.loads((tiny_run / "results.json").read_text())
    assert results["left_out_on_water"] == {"bgmaps": 0, "wc3maps512": 3}
    assert note in (tiny_run / "results.md").read_text().replace("Left out", "left out")
    problems = results["protocols"]["strict"]["families"]["wc3maps512"]["problems"]
    assert all(line <= 25 for _, line in problems)  # lines 26-28 are the water problems


def write_forest_pair(folder: Path) -> tuple[Path, list[int]]:
    """``folder/wc3maps512/forest``: the fixture's terrain map with 12 land problems and, as the earlier release's
    Warcraft III files have them, a problem starting on a tree (line 6) and one ending on a tree (line 11)."""
    from conftest import TERRAIN_ROWS, legacy_problems, write_legacy_pair

    land = legacy_problems(TERRAIN_ROWS, count=12, seed=2)
    trees = [((1, 1), (5, 3), 6.41), ((0, 0), (2, 9), 9.83)]  # (1, 1) and (2, 9) are T cells
    path = write_legacy_pair(folder / "wc3maps512", "forest", TERRAIN_ROWS, land[:4] + trees[:1] + land[4:8]
                             + trees[1:] + land[8:])
    return path, [2, 3, 4, 5, 7, 8, 9, 10, 12, 13, 14, 15]


def test_tree_problems_left_out_of_the_evaluation_and_counted(tmp_path, capsys):
    """A problem on a blocked cell (the earlier release lists some on trees) no longer makes the evaluation refuse
    the whole family: like the water problems it is left out before sampling and counted, with the first one's
    file:line; ``python -m jaxnav.astar`` still reports it as an error of the file."""
    import jaxnav.astar as astar_cmd
    from jaxnav.errors import MapFormatError
    from jaxnav.maps.mapio import load_pair

    path, kept_lines = write_forest_pair(tmp_path)
    with pytest.raises(MapFormatError, match=":6: start \\(x=1, y=1\\) is on a blocked cell"):
        load_pair(path)
    assert astar_cmd.main([str(path)]) == 2
    assert f"error: {path}:6: start (x=1, y=1) is on a blocked cell" in capsys.readouterr().err
    cache = solvers.MapCache()
    [scen] = cache.scenarios([path])
    assert len(scen) == 12 and scen.lines.tolist() == kept_lines
    assert scen.positions().tolist() == [line - 2 for line in kept_lines]  # positions in the file kept
    assert cache.left_out_blocked([path]) == (2, f"{path}:6") and cache.left_out([path]) == 0
    grid = cache.grid(path)
    assert not grid.blocked[scen.start[:, 0], scen.start[:, 1]].any()
    assert not grid.blocked[scen.goal[:, 0], scen.goal[:, 1]].any()


def test_cli_counts_the_tree_problems(tmp_path, tiny_run, capsys):
    path, _ = write_forest_pair(tmp_path / "maps")
    argv = ["--run", str(tiny_run), "--maps", str(tmp_path / "maps"), "--agents", "greedy", "--paths-per-map", "6",
            "--maps-per-family", "1", "--time-paths", "0", "--generous-factor", "0", "--no-plots", "--json"]
    assert evaluate_cmd.main(argv) == 0
    out, err = capsys.readouterr()
    note = (f"left out 2 problems that start or end on a blocked cell (@, O or T; the earlier release lists some on "
            f"trees): wc3maps512 2 (first {path}:6)")
    assert f"note: {note}" in err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["families"]["wc3maps512"]["astar"]["paths"] == 6
    results = json.loads((tiny_run / "results.json").read_text())
    assert results["left_out_on_blocked"] == {"wc3maps512": {"problems": 2, "first": f"{path}:6"}}
    assert results["left_out_on_water"] == {"wc3maps512": 0}
    assert note in (tiny_run / "results.md").read_text().replace("Left out", "left out")
    problems = results["protocols"]["strict"]["families"]["wc3maps512"]["problems"]
    assert not {line for _, line in problems} & {6, 11}


def test_problems_of_scenario_files_are_the_evaluations_type(tiny_maps):
    """jaxnav.problems reads scenario files into the one Problems type; its A* step counts and budgets, the
    evaluation's Problems of the same file (no maps held: read from their files) rolled out the same."""
    from jaxnav.evaluation.problems import sample_problems, strict_sampling
    from jaxnav.evaluation.solvers import MapCache, astar_steps
    from jaxnav.sim.problems import Problems

    scen = sorted(tiny_maps.glob("*.map.scen"))[1]
    every = jaxnav.problems(scen)
    assert isinstance(every, Problems) and every.family == scen.name.removesuffix(".map.scen")
    assert every.map_paths == (str(scen),) and every.grids[0].name == every.map_names[0]
    assert len(every) == 40 and (every.astar_steps > 0).all()
    np.testing.assert_array_equal(every.budgets("strict"), 2 * every.astar_steps)
    with pytest.raises(InputError, match="scenario files list their own starts"):
        jaxnav.problems(scen, [(0, 0)], [(1, 1)])
    with pytest.raises(InputError, match="give starts and goals"):
        jaxnav.problems(np.zeros((8, 8), bool))

    cache = MapCache()
    sampled = sample_problems("tiny", cache.scenarios([scen]), strict_sampling(300), 12, 1, 0)
    assert isinstance(sampled, Problems) and sampled.grids is None and sampled.astar_steps is None
    out = jaxnav.rollout("greedy", sampled)
    keys = {k: i for i, k in enumerate(every.keys())}
    picked = every.take(np.array([keys[k] for k in sampled.keys()]))
    same = jaxnav.rollout("greedy", picked)
    np.testing.assert_array_equal(out.success, same.success)
    np.testing.assert_array_equal(out.steps, same.steps)
    np.testing.assert_array_equal(picked.astar_steps, astar_steps(sampled, cache.grids(sampled)))


def test_plot_paths_draws_one_map_at_a_time(tiny_maps):
    scens = sorted(tiny_maps.glob("*.map.scen"))
    both = jaxnav.problems(scens)
    assert both.family == "scenarios" and len(both.grids) == 2 and set(both.map_index) == {0, 1}
    first = both.take(np.flatnonzero(both.map_index == 0)[:3])
    assert jaxnav.plot_paths(first, jaxnav.rollout("greedy", first)) is not None
    with pytest.raises(InputError, match="lie on 2 maps"):
        jaxnav.plot_paths(both.take(np.array([0, len(both) - 1])))


def test_ablation_table_of_real_evaluations(tiny_maps, tiny_run, tmp_path, capsys):
    """``python -m jaxnav.ablation`` over run folders ``python -m jaxnav.evaluate`` wrote: each cell is the runs' own
    entries (strict, its 10x budget, the paper's rules and collisions), the planners beside; runs evaluated on other
    problems are refused."""
    import shutil

    import jaxnav.ablation as ablation_cmd

    runs = [tmp_path / name for name in ("a", "b", "other")]
    for run, seed in zip(runs, (1, 1, 2)):
        shutil.copytree(tiny_run, run)
        argv = ["--run", str(run), "--maps", str(tiny_maps), "--paths-per-map", "4", "--maps-per-family", "2",
                "--seed", str(seed), "--protocol", "both", "--time-paths", "0", "--no-plots",
                "--agents", "lstm,greedy" if run.name == "a" else "lstm"]
        assert evaluate_cmd.main(argv) == 0
    capsys.readouterr()
    table = jaxnav.ablation_table([jaxnav.Stage("net", "lstm", (str(runs[0]), str(runs[1])))], beside=("greedy",))
    a = json.loads((runs[0] / "results.json").read_text())["protocols"]
    cells = {row.label: row.cells for row in table.rows}
    for view, proto, key in (("strict", "strict", "success_rate"), ("strict-10x", "strict", "generous_success_rate"),
                             ("paper", "paper", "success_rate"), ("paper-collisions", "paper", "collisions")):
        for name, label in (("lstm", "net"), ("greedy", "greedy")):
            want = a[proto]["families"]["tiny"]["agents"][name][key]
            got = cells[label][view]["tiny"]
            assert got.values == ((want, want) if label == "net" else (want,))  # b is a's twin: same weights, problems
    assert table.problems == {"tiny": 8}
    assert ablation_cmd.main(["--stage", f"net=lstm@{runs[0]},{runs[2]}", "--beside", ""]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"error: {runs[2]}: other problems than {runs[0]} on tiny (strict): evaluate both with the same "
                   f"--families/--split/--paths-per-map/--maps-per-family/--seed")
