"""A* and distance fields (jaxnav.planning.optimal) against the Moving AI lengths and slow references."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

import jaxnav.astar as astar_cmd
from jaxnav.maps.mapio import GridMap, Scenarios, load_pair, map_path_for_scen, write_map, write_scen
from jaxnav.moves import DCOL, DROW, STEP_COST, move_legal
from jaxnav.planning import optimal as A
from jaxnav.testing.paths import astar_python

PER_FILE = 15  # problems per scenario file, spread evenly over the file (so over all buckets)
RTOL = 1e-5


def grid_of(rows: list[str]) -> np.ndarray:
    """bool[H, W] from text rows ('@' blocked)."""
    return np.array([[ch == "@" for ch in row] for row in rows])


def random_problem(rng, max_side=16):
    """A random small map with a passable start and goal."""
    height, width = (int(v) for v in rng.integers(1, max_side + 1, size=2))
    blocked = rng.random((height, width)) < rng.uniform(0.0, 0.45)
    start = (int(rng.integers(height)), int(rng.integers(width)))
    goal = (int(rng.integers(height)), int(rng.integers(width)))
    blocked[start] = blocked[goal] = False
    return blocked, start, goal


def assert_valid_path(blocked, start, goal, cells, actions, length, cut_corners=False):
    """Cells and actions agree, every move is legal, the length is the sum of the step costs."""
    assert cells.dtype == np.int32 and actions.dtype == np.int32
    assert cells.shape == (len(actions) + 1, 2)
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    for i, k in enumerate(actions.tolist()):
        r, c = (int(v) for v in cells[i])
        assert move_legal(blocked, r, c, k, cut_corners), (i, r, c, k)
        assert (cells[i + 1] == (r + DROW[k], c + DCOL[k])).all()
    assert A.path_length(actions) == pytest.approx(length, rel=1e-12, abs=1e-12)


def even_sample(scen: Scenarios, count: int) -> Scenarios:
    return scen.take(A.spread_indices(len(scen), count))


# ----------------------------------------------------------------------------------------------
# The shared Moving AI problems: an even sample from every scenario file of every folder.


def sampled_pair(scen_path, folder, count):
    """The map beside ``scen_path`` and ``count`` of its problems spread evenly over the file.

    Only the sampled lines are parsed (copied into ``folder`` beside a link to the map), so a
    12,000-line file costs no more than a short one.
    """
    lines = scen_path.read_text().splitlines()
    body = [i for i, line in enumerate(lines) if i > 0 and line.strip()]
    keep = [body[j] for j in A.spread_indices(len(body), count)]
    map_path = map_path_for_scen(scen_path)
    local = folder / scen_path.name
    (folder / map_path.name).symlink_to(map_path)
    local.write_text("\n".join([lines[0]] + [lines[i] for i in keep]) + "\n")
    grid, scen = load_pair(local)
    return grid, scen, np.asarray(keep) + 1  # the 1-based lines in the original file


@pytest.mark.parametrize("folder", ["dao", "maze", "random"])
def test_listed_optimal_lengths_every_file(movingai, folder, tmp_path):
    files = sorted((movingai / folder).glob("*.map.scen"))
    assert files, f"no scenario files in {movingai / folder}"
    failures = []
    for n, path in enumerate(files):
        sub = tmp_path / str(n)
        sub.mkdir()
        grid, sample, lines = sampled_pair(path, sub, PER_FILE)
        assert len(sample) == min(PER_FILE, len(lines))
        ws = A.make_workspace(grid.blocked)
        lengths, expanded = A.solve_many(grid.blocked, sample.start, sample.goal, workspace=ws)
        tol = RTOL * np.maximum(1.0, sample.optimal)
        for j in np.flatnonzero(~(np.abs(lengths - sample.optimal) <= tol)):
            failures.append(f"{path.name}:{lines[j]} ours {lengths[j]!r} listed {sample.optimal[j]!r}")
        assert (expanded >= 1).all()
        # Full paths on two of them: valid, same length and count as the batch entry point.
        mid = len(sample) // 2
        for j in (0, mid):
            res = A.astar(grid.blocked, sample.start[j], sample.goal[j], workspace=ws)
            assert res.length == lengths[j] and res.expanded == expanded[j]
            assert_valid_path(grid.blocked, sample.start[j], sample.goal[j], res.cells, res.actions, res.length)
        # The goal distance field agrees with A* at the start, and its path is as long.
        field = A.distance_field(grid.blocked, sample.goal[mid])
        assert field[tuple(sample.start[mid])] == pytest.approx(lengths[mid], rel=1e-12)
        cells, actions = A.field_path(grid.blocked, field, sample.start[mid], sample.goal[mid])
        assert_valid_path(grid.blocked, sample.start[mid], sample.goal[mid], cells, actions, lengths[mid])
    assert not failures, f"{len(failures)} mismatches: " + "; ".join(failures[:10])


def test_weight_25_valid_and_not_shorter(movingai):
    grid, scen = load_pair(movingai / "dao" / "den312d.map.scen")
    sample = even_sample(scen, 40)
    ws = A.make_workspace(grid.blocked)
    exp1 = exp25 = 0
    for s, g, opt in zip(sample.start, sample.goal, sample.optimal):
        r1 = A.astar(grid.blocked, s, g, workspace=ws)
        r25 = A.astar(grid.blocked, s, g, weight=25.0, workspace=ws)
        assert_valid_path(grid.blocked, s, g, r25.cells, r25.actions, r25.length)
        assert r25.length >= opt - RTOL * max(1.0, opt)
        exp1 += r1.expanded
        exp25 += r25.expanded
    assert exp25 < exp1  # the point of the weight


# ----------------------------------------------------------------------------------------------
# Against the plain-Python reference: same rules and tie-break, so identical results.


def test_matches_reference_on_random_maps():
    rng = np.random.default_rng(20260)
    for trial in range(250):
        blocked, start, goal = random_problem(rng)
        ws = A.make_workspace(blocked)
        for weight in (1.0, 25.0):
            for cut in (False, True):
                res = A.astar(blocked, start, goal, weight=weight, cut_corners=cut, workspace=ws)
                ref_len, ref_exp, ref_cells = astar_python(blocked, start, goal, weight=weight, cut_corners=cut)
                where = (trial, weight, cut, start, goal)
                assert res.expanded == ref_exp, where
                if math.isinf(ref_len):
                    assert math.isinf(res.length) and res.cells.shape == (0, 2) and res.actions.shape == (0,), where
                    continue
                assert res.length == ref_len, where
                assert [tuple(c) for c in res.cells.tolist()] == ref_cells, where
                assert_valid_path(blocked, start, goal, res.cells, res.actions, res.length, cut)


def test_solve_many_matches_astar_and_reuses_workspace():
    rng = np.random.default_rng(7)
    blocked = rng.random((24, 31)) < 0.3
    free = np.argwhere(~blocked)
    pick = rng.integers(len(free), size=(60, 2))
    starts, goals = free[pick[:, 0]], free[pick[:, 1]]
    ws = A.make_workspace(blocked)
    lengths, expanded = A.solve_many(blocked, starts, goals, workspace=ws)
    assert lengths.dtype == np.float64 and expanded.dtype == np.int64 and lengths.shape == (60,)
    for i in range(60):
        ref_len, ref_exp, _ = astar_python(blocked, starts[i], goals[i])
        assert expanded[i] == ref_exp
        assert lengths[i] == ref_len or (math.isinf(ref_len) and math.isinf(lengths[i]))
    # Stamps wrap around without stale state: force the generation counter near its limit.
    ws.counter[0] = A._STAMP_LIMIT - 3
    again, again_exp = A.solve_many(blocked, starts, goals, workspace=ws)
    assert np.array_equal(again, lengths) and np.array_equal(again_exp, expanded)
    assert ws.counter[0] < 1000
    with pytest.raises(ValueError, match="different map"):
        A.astar(~blocked, starts[0], goals[0], workspace=ws)


def test_bad_arguments():
    blocked = np.zeros((3, 4), bool)
    with pytest.raises(ValueError, match="outside"):
        A.astar(blocked, (0, 0), (3, 0))
    with pytest.raises(ValueError, match="weight"):
        A.astar(blocked, (0, 0), (1, 1), weight=0.5)
    with pytest.raises(ValueError, match="outside"):
        A.solve_many(blocked, [[0, 0]], [[0, 4]])
    with pytest.raises(ValueError, match="shape"):
        A.solve_many(blocked, [[0, 0], [1, 1]], [[0, 1]])
    with pytest.raises(ValueError, match="shape"):
        A.field_action(blocked, np.zeros((4, 3)), (0, 0), (1, 1))


# ----------------------------------------------------------------------------------------------
# Hand-made maps with known answers.


def test_corner_cutting_rule():
    side_blocked = grid_of([".@", ".."])  # SE from (0,0) passes the blocked (0,1)
    assert A.astar(side_blocked, (0, 0), (1, 1)).length == 2.0
    res = A.astar(side_blocked, (0, 0), (1, 1), cut_corners=True)
    assert res.length == math.sqrt(2) and res.actions.tolist() == [1]
    diagonal_gap = grid_of([".@", "@."])  # only a corner-cutting move connects the two cells
    res = A.astar(diagonal_gap, (0, 0), (1, 1))
    assert math.isinf(res.length) and res.expanded == 1 and res.cells.shape == (0, 2)
    assert A.astar(diagonal_gap, (0, 0), (1, 1), cut_corners=True).length == math.sqrt(2)
    assert math.isinf(A.distance_field(diagonal_gap, (1, 1))[0, 0])
    assert A.distance_field(diagonal_gap, (1, 1), cut_corners=True)[0, 0] == math.sqrt(2)
    assert A.field_actions(diagonal_gap, A.distance_field(diagonal_gap, (1, 1), True), (1, 1),
                           cut_corners=True)[0, 0] == 1


def test_unreachable_goal():
    blocked = grid_of([  # the pocket at the top right, (0..1, 5..7), is walled off
        "....@...",
        "....@...",
        "....@@@@",
        "........",
    ])
    assert math.isinf(astar_python(blocked, (0, 0), (0, 5))[0])
    res = A.astar(blocked, (0, 0), (0, 5))
    ref_len, ref_exp, _ = astar_python(blocked, (0, 0), (0, 5))
    assert math.isinf(res.length) and math.isinf(ref_len) and res.expanded == ref_exp
    assert res.cells.shape == (0, 2) and res.actions.shape == (0,)
    lengths, _ = A.solve_many(blocked, [[0, 0]], [[0, 5]])
    assert math.isinf(lengths[0])
    field = A.distance_field(blocked, (0, 5))
    assert math.isinf(field[0, 0]) and field[0, 5] == 0.0 and field[1, 7] == 1 + math.sqrt(2)
    assert np.isinf(field[blocked]).all() and np.isinf(field[3]).all()
    cells, actions = A.field_path(blocked, field, (0, 0), (0, 5))
    assert cells.shape == (0, 2) and actions.shape == (0,)
    assert A.field_action(blocked, field, (0, 0), (0, 5)) == -1
    blocked_goal = np.zeros((3, 3), bool)
    blocked_goal[1, 1] = True
    assert np.isinf(A.distance_field(blocked_goal, (1, 1))).all()
    assert math.isinf(A.astar(blocked_goal, (0, 0), (1, 1)).length)


def test_start_equals_goal(tiny_maze):
    res = A.astar(tiny_maze, (2, 2), (2, 2))
    assert res.length == 0.0 and res.expanded == 1
    assert res.cells.tolist() == [[2, 2]] and res.actions.shape == (0,)
    field = A.distance_field(tiny_maze, (2, 2))
    assert A.field_action(tiny_maze, field, (2, 2), (2, 2)) == -1
    cells, actions = A.field_path(tiny_maze, field, (2, 2), (2, 2))
    assert cells.tolist() == [[2, 2]] and actions.shape == (0,)


def test_tiny_maze_known_distances(tiny_maze):
    # tiny_maze rows: "....." ".@@@." ".@..." ".@.@." "...@."; goal at the bottom right.
    field = A.distance_field(tiny_maze, (4, 4))
    assert field[4, 4] == 0.0 and field[3, 4] == 1.0 and field[2, 4] == 2.0
    assert field[2, 3] == 3.0  # SE to (3, 4) would cut the blocked (3, 3)
    assert field[0, 0] == 8.0  # along the top row, then down the right column
    assert field[4, 0] == 8.0  # E, E, N, N, E, E, S, S: both diagonals on the way cut corners
    assert math.isinf(field[1, 1]) and math.isinf(field[3, 3])


def test_field_tie_break_exact_angle_tie():
    # Goal straight south (90 deg) behind a wall cell: E (0 deg) and W (180 deg) are both optimal
    # and both 90 deg off, so the lower index, E, wins.
    blocked = grid_of([".....", "..@..", ".....", "....."])
    field = A.distance_field(blocked, (3, 2))
    assert field[0, 2] == pytest.approx(3 + math.sqrt(2))  # E, S, S, SW
    assert A.field_action(blocked, field, (0, 2), (3, 2)) == 0
    # Open map, goal at (2, 1) from (0, 0): S and SE are optimal; SE (45) is nearer atan2(2, 1) = 63 deg.
    open3 = np.zeros((3, 3), bool)
    assert A.field_action(open3, A.distance_field(open3, (2, 1)), (0, 0), (2, 1)) == 1
    # Goal at (1, 2) from (0, 0): E and SE are optimal; SE (45) is nearer atan2(1, 2) = 27 deg than E.
    assert A.field_action(open3, A.distance_field(open3, (1, 2)), (0, 0), (1, 2)) == 1


# ----------------------------------------------------------------------------------------------
# Distance fields and field paths on random maps against slow references.


def reference_field_action(blocked, field, cell, goal, cut_corners=False):
    """Optimal legal moves by a plain loop, tie-broken by the angle difference (in radians)."""
    r, c = cell
    if (r, c) == tuple(goal) or blocked[r, c] or not math.isfinite(field[r, c]):
        return -1
    theta = math.atan2(goal[0] - r, goal[1] - c)
    best, best_diff = -1, math.inf
    for k in range(8):
        if not move_legal(blocked, r, c, k, cut_corners):
            continue
        nxt = field[r + DROW[k], c + DCOL[k]]
        if not abs(field[r, c] - (STEP_COST[k] + nxt)) <= 1e-9 * max(1.0, field[r, c]):
            continue
        diff = abs((k * math.pi / 4 - theta + math.pi) % (2 * math.pi) - math.pi)
        if diff < best_diff - 1e-9:
            best, best_diff = k, diff
    return best


def test_distance_field_matches_reference_astar_everywhere():
    rng = np.random.default_rng(11)
    for trial in range(30):
        blocked, _, goal = random_problem(rng, max_side=11)
        for cut in (False, True):
            field = A.distance_field(blocked, goal, cut_corners=cut)
            assert field.shape == blocked.shape and field.dtype == np.float64
            for r, c in np.ndindex(*blocked.shape):
                if blocked[r, c]:
                    assert math.isinf(field[r, c])
                    continue
                ref_len, _, _ = astar_python(blocked, (r, c), goal, cut_corners=cut)
                assert field[r, c] == pytest.approx(ref_len, rel=1e-12, abs=1e-12), (trial, cut, r, c)


def test_field_path_optimal_and_tie_broken():
    rng = np.random.default_rng(5)
    for trial in range(60):
        blocked, start, goal = random_problem(rng)
        cut = bool(trial % 2)
        field = A.distance_field(blocked, goal, cut_corners=cut)
        table = A.field_actions(blocked, field, goal, cut_corners=cut)
        assert table.shape == blocked.shape and table.dtype == np.int32
        for r, c in np.ndindex(*blocked.shape):
            expect = reference_field_action(blocked, field, (r, c), goal, cut)
            assert table[r, c] == expect, (trial, r, c)
            assert A.field_action(blocked, field, (r, c), goal, cut_corners=cut) == expect
        cells_list = np.argwhere(~blocked)[::3]
        assert np.array_equal(A.field_actions(blocked, field, goal, cells=cells_list, cut_corners=cut),
                              table[cells_list[:, 0], cells_list[:, 1]])
        cells, actions = A.field_path(blocked, field, start, goal, cut_corners=cut)
        if math.isinf(field[start]):
            assert cells.shape == (0, 2)
            continue
        assert_valid_path(blocked, start, goal, cells, actions, field[start], cut)
        assert np.array_equal(actions, table[cells[:-1, 0], cells[:-1, 1]])


def test_field_path_rejects_wrong_field(tiny_maze):
    field = A.distance_field(tiny_maze, (4, 4))
    with pytest.raises(ValueError, match="not a distance field"):
        A.field_path(tiny_maze, field, (0, 0), (2, 2))


# ----------------------------------------------------------------------------------------------
# Command line.


def run_cli(capsys, *argv):
    code = astar_cmd.main(list(map(str, argv)))
    out, err = capsys.readouterr()
    return code, out, err


def write_pair(folder, blocked, starts, goals, lengths, name="toy"):
    write_map(folder / f"{name}.map", GridMap(name, blocked))
    height, width = blocked.shape
    n = len(lengths)
    scen = Scenarios(name, height, width, np.zeros(n, np.int32), np.asarray(starts, np.int32),
                     np.asarray(goals, np.int32), np.asarray(lengths, float), np.arange(2, n + 2, dtype=np.int32))
    write_scen(folder / f"{name}.map.scen", scen)
    return folder / f"{name}.map.scen"


def test_cli_good_run_json(movingai, capsys):
    scen = movingai / "dao" / "arena.map.scen"
    code, out, _ = run_cli(capsys, scen, movingai / "maze" / "maze512-2-0.map.scen", "--max-problems", 7, "--json")
    assert code == 0
    report = json.loads(out.strip().splitlines()[-1])
    assert report["problems"] == 14 and report["mismatches"] == 0 and report["files"] == 2
    assert report["max_abs_error"] < 1e-6 and report["mean_expanded"] >= 1
    assert report["mean_seconds_per_path"] > 0
    assert [f["problems"] for f in report["per_file"]] == [7, 7]
    assert "0 mismatches" in out


def test_cli_mismatch_exit_1(tmp_path, capsys):
    blocked = grid_of(["....", ".@@.", "...."])
    starts, goals = [[0, 0], [2, 0], [0, 0]], [[2, 3], [0, 3], [0, 3]]
    lengths = [astar_python(blocked, s, g)[0] for s, g in zip(starts, goals)]
    assert lengths[1] > 3.5
    lengths[1] += 0.5  # listed longer than the true optimum: line 3 of the file
    path = write_pair(tmp_path, blocked, starts, goals, lengths)
    code, out, _ = run_cli(capsys, path, "--json")
    report = json.loads(out.strip().splitlines()[-1])
    assert code == 1 and report["mismatches"] == 1 and report["problems"] == 3
    assert report["max_abs_error"] == pytest.approx(0.5)
    assert f"{path}:3" in out  # the mismatching line is named
    # A weighted run: a longer path is "suboptimal", not a mismatch; one shorter than listed still is.
    code, out, _ = run_cli(capsys, path, "--json", "--weight", 25)
    assert code == 1 and json.loads(out.strip().splitlines()[-1])["mismatches"] == 1
    # The same file with the right lengths passes.
    lengths[1] -= 0.5
    write_pair(tmp_path, blocked, starts, goals, lengths)
    assert run_cli(capsys, path)[0] == 0


def test_cli_jobs_same_report_and_errors(tmp_path, capsys):
    blocked = grid_of(["....", ".@@.", "...."])
    starts, goals = [[0, 0], [2, 0]], [[2, 3], [0, 3]]
    lengths = [astar_python(blocked, s, g)[0] for s, g in zip(starts, goals)]
    files = []
    for i in range(3):
        (tmp_path / str(i)).mkdir()
        files.append(write_pair(tmp_path / str(i), blocked, starts, goals, lengths))
    code1, out1, _ = run_cli(capsys, *files, "--json")
    code2, out2, _ = run_cli(capsys, *files, "--json", "--jobs", 2)
    rep1, rep2 = (json.loads(o.strip().splitlines()[-1]) for o in (out1, out2))
    assert code1 == code2 == 0 and rep2["jobs"] == 2
    for key in ("files", "problems", "mismatches", "max_abs_error", "mean_expanded"):
        assert rep1[key] == rep2[key], key
    # A worker hands a bad file back as a message (an exception might not survive the pickling).
    (tmp_path / "1" / "toy.map").write_text("type octile\nheight 3\nwidth 4\nmap\n....\n.@@.\n...\n")
    rep = astar_cmd._check_file(files[1], 1.0, None)
    assert set(rep) == {"error"} and "toy.map:7: row has 3 cells" in rep["error"]
    code, _, err = run_cli(capsys, *files)
    assert code == 2 and "toy.map:7: row has 3 cells" in err


def test_cli_entry_point_subprocess(movingai):
    proc = subprocess.run([sys.executable, "-m", "jaxnav.astar", str(movingai / "dao" / "arena.map.scen"),
                           "--max-problems", "3", "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1])["problems"] == 3


@pytest.mark.parametrize("argv, needle", [
    (["{missing}"], "file not found"),
    (["{bad_map}"], "unknown map character"),
    (["{scen}", "--max-problems", "0"], "--max-problems"),
    (["{scen}", "--max-problems", "x"], "--max-problems"),
    (["{scen}", "--max-problems", "-3"], "--max-problems"),
    (["{scen}", "--weight", "0.5"], "--weight"),
    (["{scen}", "--weight", "nan"], "--weight"),
    (["{scen}", "--jobs", "0"], "--jobs"),
    (["{scen}", "--bogus"], "unrecognized"),
    ([], "required"),
])
def test_cli_bad_input_exit_2(tmp_path, capsys, argv, needle):
    good = write_pair(tmp_path, np.zeros((2, 3), bool), [[0, 0]], [[1, 2]], [1 + math.sqrt(2)])
    bad_dir = tmp_path / "bad"
    bad_dir.mkdir()
    bad = write_pair(bad_dir, np.zeros((2, 3), bool), [[0, 0]], [[1, 2]], [1 + math.sqrt(2)])
    text = (bad_dir / "toy.map").read_text().replace("...", ".x.", 1)
    (bad_dir / "toy.map").write_text(text)
    subs = {"missing": tmp_path / "nope.map.scen", "bad_map": bad, "scen": good}
    code, out, err = run_cli(capsys, *[a.format(**subs) for a in argv])
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and needle in lines[0], err
    assert "Traceback" not in err
    if argv and argv[0] == "{bad_map}":
        assert "toy.map:5" in lines[0]  # file and line named


# ----------------------------------------------------------------------------------------------
# Terrain (water as its own class) and the earlier release's files (2-decimal lengths).


def random_terrain(rng, max_side=10) -> list[str]:
    """Text rows of a random small map with every terrain character, water in blobs and lines."""
    height, width = (int(v) for v in rng.integers(2, max_side + 1, size=2))
    chars = rng.choice(list("..GSW@OT"), size=(height, width), p=[0.3, 0.1, 0.1, 0.1, 0.25, 0.05, 0.05, 0.05])
    return ["".join(row) for row in chars]


@pytest.mark.parametrize("cut_corners", [False, True])
def test_terrain_classes_match_the_character_rule(tmp_path, cut_corners):
    """A* on each terrain class's blocked grid (``class_blocked``, what the check and the evaluation use) gives the
    length of the slow Dijkstra that reads the format's characters, for every pair of cells of one class."""
    from jaxnav.maps.mapio import class_blocked, read_map
    from jaxnav.testing.paths import terrain_dijkstra

    rng = np.random.default_rng(7)
    pairs = unreachable = water_paths = 0
    for trial in range(25):
        rows = random_terrain(rng)
        path = tmp_path / f"t{trial}.map"
        path.write_text(f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows) + "\n")
        grid = read_map(path)
        cells = [(r, c) for r in range(grid.height) for c in range(grid.width) if not grid.impassable()[r, c]]
        for s in cells:
            for g in cells[::3]:
                wet = bool(grid.on_water([s])[0])
                blocked = class_blocked(grid, wet)
                ours = A.astar(blocked, s, g, cut_corners=cut_corners).length
                ref = terrain_dijkstra(rows, s, g, cut_corners)
                assert ours == pytest.approx(ref, rel=1e-12) if math.isfinite(ref) else ours == math.inf, (rows, s, g)
                pairs += 1
                unreachable += not math.isfinite(ref)
                water_paths += wet and 1 < ref < math.inf
    assert pairs > 1000 and 0 < unreachable < pairs and water_paths > 50  # every outcome exercised


def test_reference_terrain_rule_by_hand(terrain_rows):
    from jaxnav.testing.paths import terrain_dijkstra

    # water: (1,6) -> (3,6) cannot cut the land notch at (2,6): W, S, S, E = 4 (2 sqrt 2 with corner cutting)
    assert terrain_dijkstra(terrain_rows, (1, 6), (3, 6)) == pytest.approx(4.0)
    assert terrain_dijkstra(terrain_rows, (1, 6), (3, 6), cut_corners=True) == pytest.approx(2 * math.sqrt(2))
    # land: (2,4) -> (2,7) goes round the river's foot (no diagonal past its corner): 9 straight moves
    assert terrain_dijkstra(terrain_rows, (2, 4), (2, 7)) == pytest.approx(9.0)
    # swamp is land; land and water never meet; blocked cells start nothing
    assert terrain_dijkstra(terrain_rows, (0, 2), (0, 4)) == pytest.approx(2.0)
    assert terrain_dijkstra(terrain_rows, (2, 4), (2, 5)) == math.inf
    assert terrain_dijkstra(terrain_rows, (2, 5), (2, 4)) == math.inf
    assert terrain_dijkstra(terrain_rows, (1, 1), (1, 2)) == math.inf


def test_listed_tolerance_follows_the_written_digits():
    tol = A.listed_tolerance([1.41, 100.0, 0.5], [0.005, 5e-9, 0.5])
    assert tol.tolist() == pytest.approx([0.005, 1e-3, 0.5], rel=1e-6)
    assert A.listed_tolerance([0.5, 2.0, 300.0]).tolist() == pytest.approx([1e-5, 2e-5, 3e-3])  # no precision: as before


def test_check_scenarios_water_and_two_decimals(legacy_maps):
    grid, scen = load_pair(legacy_maps / "wc3maps512" / "lakeside.map.scen")
    rep = A.check_scenarios(grid, scen)
    assert rep["problems"] == 27 and rep["on_water"] == 3 and rep["mismatches"] == 0 and rep["unreachable"] == 0
    assert 0 < rep["max_abs_error"] <= 0.005 + 1e-9  # the listed lengths are rounded to 2 decimals
    # A length off by more than half a unit of its last digit is a mismatch (2.83 listed as 2.82).
    wrong = [i for i in range(len(scen)) if scen.optimal[i] == pytest.approx(2.41, abs=1e-9)][:1]
    assert wrong
    off = dataclasses.replace(scen, optimal=np.where(np.arange(len(scen)) == wrong[0], 2.40, scen.optimal))
    rep = A.check_scenarios(grid, off)
    assert rep["mismatches"] == 1 and rep["first_mismatches"][0]["line"] == int(scen.lines[wrong[0]])
    # a problem from water to land has no path
    cross = scen.take(np.array([len(scen) - 1]))
    cross = dataclasses.replace(cross, goal=np.array([[0, 0]], np.int32))
    rep = A.check_scenarios(grid, cross)
    assert rep["on_water"] == 1 and rep["unreachable"] == 1 and rep["mismatches"] == 1


def test_eight_decimal_files_stay_exact(tmp_path):
    """A ``version 1`` file's 8-decimal lengths are held to the relative tolerance, as before."""
    blocked = grid_of(["....", ".@@.", "...."])
    starts, goals = [[0, 0], [2, 0]], [[2, 3], [0, 3]]
    lengths = [astar_python(blocked, s, g)[0] for s, g in zip(starts, goals)]
    path = write_pair(tmp_path, blocked, starts, goals, [lengths[0] + 1e-4, lengths[1]])
    grid, scen = load_pair(path)
    assert scen.precision.tolist() == pytest.approx([5e-9, 5e-9])
    assert A.check_scenarios(grid, scen)["mismatches"] == 1


def test_cli_earlier_release_files(legacy_maps, capsys):
    files = sorted(legacy_maps.glob("*/*.map.scen"))
    code, out, _ = run_cli(capsys, *files, "--json")
    report = json.loads(out.strip().splitlines()[-1])
    assert code == 0 and report["files"] == 2 and report["problems"] == 43
    assert report["mismatches"] == 0 and report["on_water"] == 3
    assert "half a unit" in report["tolerance"]
    assert "lakeside.map.scen: 27 problems, 0 mismatches" in out and "3 on water" in out
    # a wrong 2-decimal length fails the check and names its line
    scen = legacy_maps / "wc3maps512" / "lakeside.map.scen"
    lines = scen.read_text().splitlines()
    head, length = lines[2].rsplit("\t", 1)
    lines[2] = f"{head}\t{float(length) + 0.02:.2f}"
    scen.write_text("\n".join(lines) + "\n")
    code, out, _ = run_cli(capsys, scen)
    assert code == 1 and f"mismatch at {scen}:3" in out


@pytest.mark.parametrize("edit, needle", [
    (lambda lines: ["version 2"] + lines[1:], ":1: expected 'version 1' (or 'version 1.0'), got 'version 2'"),
    (lambda lines: lines[:3] + [lines[3] + "\t7"] + lines[4:], ":4: expected 9 fields, found 10"),
    (lambda lines: lines[:1] + ["0\tmaps/wc3maps512/lakeside.map\t12\t7\t0\t6\t1\t5\t1.41"] + lines[2:],
     ":2: start (x=0, y=6) is on a blocked cell"),
])
def test_cli_bad_earlier_release_file_one_error_line(legacy_maps, capsys, edit, needle):
    scen = legacy_maps / "wc3maps512" / "lakeside.map.scen"
    scen.write_text("\n".join(edit(scen.read_text().splitlines())) + "\n")
    code, out, err = run_cli(capsys, scen)
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert code == 2 and len(lines) == 1 and f"{scen}{needle}" in lines[0], err
    assert "Traceback" not in err


def test_cli_earlier_release_subprocess(legacy_maps):
    proc = subprocess.run([sys.executable, "-m", "jaxnav.astar", *map(str, sorted(legacy_maps.glob("*/*.map.scen")))],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "total (2 files): 43 problems, 0 mismatches" in proc.stdout and "3 on water" in proc.stdout
