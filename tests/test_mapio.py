"""Moving AI file formats: every malformed case names file and line; real files round-trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from jaxnav.errors import JaxnavError, MapFormatError
from jaxnav.maps.mapio import (
    GridMap,
    class_blocked,
    find_scenario_files,
    format_map,
    load_pair,
    map_base_name,
    map_path_for_scen,
    read_map,
    read_scen,
    write_map,
    write_scen,
)

# 4 rows x 5 columns; (x, y) = (col, row). Blocked: (1,1) '@', (3,2) 'T'.
MAP_ROWS = [".....", ".@...", "...T.", "G...S"]
MAP_TEXT = "type octile\nheight 4\nwidth 5\nmap\n" + "\n".join(MAP_ROWS) + "\n"


def scen_line(bucket=0, name="tiny.map", w=5, h=4, sx=0, sy=0, gx=4, gy=3, length="5.24264069"):
    return f"{bucket}\t{name}\t{w}\t{h}\t{sx}\t{sy}\t{gx}\t{gy}\t{length}"


SCEN_TEXT = "version 1\n" + scen_line() + "\n" + scen_line(0, sx=2, sy=0, gx=4, gy=0, length="2") + "\n"


def write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def expect_error(fn, path: Path, line: int | None, fragment: str):
    with pytest.raises(MapFormatError) as info:
        fn(path)
    err = info.value
    text = str(err)
    assert "\n" not in text
    assert err.path == str(path) and text.startswith(str(path))
    assert err.line == line, text
    if line is not None:
        assert f"{path}:{line}:" in text
    assert fragment in text, text


def test_valid_tiny_pair(tmp_path):
    map_path = write(tmp_path, "tiny.map", MAP_TEXT)
    grid = read_map(map_path)
    assert grid.name == "tiny" and grid.blocked.shape == (4, 5)
    assert grid.blocked.sum() == 2 and grid.blocked[1, 1] and grid.blocked[2, 3]  # T is blocked
    assert not grid.blocked[3, 0] and not grid.blocked[3, 4]  # G and S are passable
    scen_path = write(tmp_path, "tiny.map.scen", SCEN_TEXT)
    grid2, scen = load_pair(scen_path)
    assert np.array_equal(grid2.blocked, grid.blocked)
    assert len(scen) == 2 and scen.map_name == "tiny" and (scen.height, scen.width) == (4, 5)
    assert scen.start.tolist() == [[0, 0], [0, 2]]  # (row, col) from (x, y)
    assert scen.goal.tolist() == [[3, 4], [0, 4]]
    assert scen.lines.tolist() == [2, 3]
    assert scen.optimal.tolist() == [5.24264069, 2.0]


def test_crlf_and_trailing_blank_lines_accepted(tmp_path):
    path = write(tmp_path, "crlf.map", MAP_TEXT.replace("\n", "\r\n") + "\r\n\r\n")
    assert read_map(path).blocked.sum() == 2


MAP_CASES = {
    "wrong header": (MAP_TEXT.replace("type octile", "type octagon"), 1, "type octile"),
    "empty file": ("", 1, "type octile"),
    "height key misspelt": (MAP_TEXT.replace("height 4", "heigth 4"), 2, "height"),
    "height not an integer": (MAP_TEXT.replace("height 4", "height four"), 2, "not an integer"),
    "height zero": (MAP_TEXT.replace("height 4", "height 0"), 2, "positive"),
    "width negative": (MAP_TEXT.replace("width 5", "width -5"), 3, "positive"),
    "width missing value": (MAP_TEXT.replace("width 5", "width"), 3, "width"),
    "no map line": (MAP_TEXT.replace("map\n", "mop\n"), 4, "'map'"),
    "header only": ("type octile\nheight 4\n", 3, "width"),
    "ragged row": (MAP_TEXT.replace(".@...", ".@.."), 6, "row has 4 cells"),
    "row too long": (MAP_TEXT.replace("G...S", "G...S."), 8, "expected width 5"),
    "too few rows": (MAP_TEXT.replace("G...S\n", ""), 8, "found 3"),
    "too many rows": (MAP_TEXT + ".....\n", 9, "found 5"),
    "unknown character": (MAP_TEXT.replace("...T.", "..X.."), 7, "'X'"),
    "control character": (MAP_TEXT.replace("...T.", "..\x0c.."), 7, "unknown map character"),
    "space in row": (MAP_TEXT.replace("...T.", ".. ..") , 7, "unknown map character"),
}


@pytest.mark.parametrize("case", sorted(MAP_CASES))
def test_bad_map(tmp_path, case):
    text, line, fragment = MAP_CASES[case]
    expect_error(read_map, write(tmp_path, "bad.map", text), line, fragment)


def test_non_ascii_map(tmp_path):
    data = MAP_TEXT.replace("...T.", "..é..").encode("utf-8")
    expect_error(read_map, write(tmp_path, "bad.map", data), 7, "non-ASCII")


def test_missing_and_folder_map(tmp_path):
    expect_error(read_map, tmp_path / "nothing.map", None, "not found")
    (tmp_path / "dir.map").mkdir()
    expect_error(read_map, tmp_path / "dir.map", None, "folder")


SCEN_CASES = {
    "no version line": (SCEN_TEXT.replace("version 1\n", ""), 1, "version 1"),
    "version 2": (SCEN_TEXT.replace("version 1", "version 2"), 1, "version 1"),
    "empty file": ("", 1, "version 1"),
    "no problems": ("version 1\n\n", 2, "no problems"),
    "too few fields": ("version 1\n" + scen_line().rsplit("\t", 1)[0] + "\n", 2, "expected 9 fields, found 8"),
    "too many fields": ("version 1\n" + scen_line() + "\t7\n", 2, "found 10"),
    "non-numeric coordinate": ("version 1\n" + scen_line(sx="a") + "\n", 2, "integers"),
    "float coordinate": ("version 1\n" + scen_line(gy="2.5") + "\n", 2, "integers"),
    "non-numeric bucket": ("version 1\n" + scen_line(bucket="b") + "\n", 2, "integers"),
    "negative bucket": ("version 1\n" + scen_line(bucket=-1) + "\n", 2, "bucket"),
    "non-numeric length": ("version 1\n" + scen_line(length="long") + "\n", 2, "not a number"),
    "infinite length": ("version 1\n" + scen_line(length="inf") + "\n", 2, "finite"),
    "negative length": ("version 1\n" + scen_line(length="-1") + "\n", 2, ">= 0"),
    "zero size": ("version 1\n" + scen_line(w=0) + "\n", 2, "positive"),
    "start outside (x = width)": (SCEN_TEXT + scen_line(sx=5) + "\n", 4, "start (5, 0) outside"),
    "goal outside (y < 0)": (SCEN_TEXT + scen_line(gy=-1) + "\n", 4, "goal (4, -1) outside"),
    "map name changes": (SCEN_TEXT + scen_line(name="other.map") + "\n", 4, "differs"),
    "map size changes": (SCEN_TEXT + scen_line(w=6) + "\n", 4, "differs"),
}


@pytest.mark.parametrize("case", sorted(SCEN_CASES))
def test_bad_scen(tmp_path, case):
    text, line, fragment = SCEN_CASES[case]
    expect_error(read_scen, write(tmp_path, "bad.map.scen", text), line, fragment)


PAIR_CASES = {
    "start on a blocked cell": (SCEN_TEXT + scen_line(sx=1, sy=1) + "\n", 4, "start (x=1, y=1) is on a blocked cell"),
    "goal on a blocked cell (T)": (SCEN_TEXT + scen_line(gx=3, gy=2) + "\n", 4, "goal (x=3, y=2)"),
    "map name differs from the map": (SCEN_TEXT.replace("tiny.map", "huge.map"), 2, "'huge'"),
    "map size differs from the map": (SCEN_TEXT.replace("\t5\t4\t", "\t6\t4\t"), 2, "6x4"),
}


@pytest.mark.parametrize("case", sorted(PAIR_CASES))
def test_bad_pair(tmp_path, case):
    text, line, fragment = PAIR_CASES[case]
    write(tmp_path, "tiny.map", MAP_TEXT)
    expect_error(load_pair, write(tmp_path, "tiny.map.scen", text), line, fragment)


def test_missing_map_beside_scen(tmp_path):
    expect_error(load_pair, write(tmp_path, "tiny.map.scen", SCEN_TEXT), None, "no map file tiny.map")


def test_scen_name_rules(tmp_path):
    assert map_base_name("maps/random/random512-25-0.map") == "random512-25-0"
    assert map_base_name("a\\b\\c.map") == "c"
    assert map_path_for_scen(tmp_path / "x.map.scen") == tmp_path / "x.map"
    with pytest.raises(MapFormatError):
        map_path_for_scen(tmp_path / "x.txt")
    with pytest.raises(JaxnavError):
        find_scenario_files(tmp_path / "absent")


def test_write_read_tiny_round_trip(tmp_path):
    grid = GridMap("tiny", np.array([[c in "@T" for c in row] for row in MAP_ROWS]))
    write_map(tmp_path / "tiny.map", grid)
    assert (tmp_path / "tiny.map").read_text() == format_map(grid)
    back = read_map(tmp_path / "tiny.map")
    assert back.name == "tiny" and np.array_equal(back.blocked, grid.blocked)
    assert back.fingerprint() == grid.fingerprint()
    moved = GridMap("tiny", np.roll(grid.blocked, 1, axis=1))
    assert moved.fingerprint() != grid.fingerprint()


def _sample_pairs(root: Path) -> list[Path]:
    """Every maze/ and random/ file and a spread of dao/ ones (small and large)."""
    files = find_scenario_files(root)
    dao = [f for f in files if f.parent.name == "dao"]
    rest = [f for f in files if f.parent.name != "dao"]
    return rest[::3] + dao[::10]


def test_real_files_round_trip(movingai, tmp_path):
    files = _sample_pairs(movingai)
    assert len(files) >= 20
    for scen_path in files:
        grid, scen = load_pair(scen_path)
        write_map(tmp_path / f"{grid.name}.map", grid)
        write_scen(tmp_path / f"{grid.name}.map.scen", scen)
        grid2, scen2 = load_pair(tmp_path / f"{grid.name}.map.scen")
        assert grid2.name == grid.name and np.array_equal(grid2.blocked, grid.blocked)
        for field in ("bucket", "start", "goal", "optimal"):
            assert np.array_equal(getattr(scen2, field), getattr(scen, field)), (scen_path, field)
        assert (scen2.height, scen2.width, scen2.map_name) == (scen.height, scen.width, scen.map_name)


def test_random_scen_map_field_compares_by_base_name(movingai):
    scen_path = movingai / "random" / "random512-25-0.map.scen"
    first = scen_path.read_text().splitlines()[1].split("\t")[1]
    assert first == "maps/random/random512-25-0.map"
    grid, scen = load_pair(scen_path)
    assert scen.map_name == grid.name == "random512-25-0"
    assert scen.start.min() >= 0 and not grid.blocked[scen.start[:, 0], scen.start[:, 1]].any()


def test_real_map_character_counts(movingai):
    # a T-marked cell is blocked: the file's @ and T together are the blocked cells
    path = movingai / "random" / "random512-40-0.map"
    text = path.read_text().split("\n", 4)[4]
    grid = read_map(path)
    assert grid.blocked.sum() == text.count("@") + text.count("T")
    assert text.count("T") > 0


# ---------------------------------------------------------------------------- terrain and the earlier release


def test_terrain_characters_as_the_format_defines_them(legacy_maps, terrain_rows):
    """``.``, ``G``, ``S`` land; ``W`` water (its own class, blocked for the simulator); ``@``, ``O``, ``T`` blocked."""
    grid = read_map(legacy_maps / "wc3maps512" / "lakeside.map")
    chars = np.array([list(row) for row in terrain_rows])
    np.testing.assert_array_equal(grid.blocked, ~np.isin(chars, list(".GS")))
    np.testing.assert_array_equal(grid.water, chars == "W")
    np.testing.assert_array_equal(grid.impassable(), np.isin(chars, list("@OT")))
    np.testing.assert_array_equal(class_blocked(grid, False), grid.blocked)
    np.testing.assert_array_equal(class_blocked(grid, True), chars != "W")
    assert grid.on_water([[0, 5], [0, 0], [2, 6]]).tolist() == [True, False, False]
    dry = read_map(legacy_maps / "bgmaps" / "AR0000SR.map")
    assert dry.water is None and not dry.on_water([[0, 5]]).any() and class_blocked(dry, True).all()


def test_version_1_0_scenario_file(legacy_maps):
    path = legacy_maps / "wc3maps512" / "lakeside.map.scen"
    first = path.read_text().splitlines()[:2]
    assert first[0] == "version 1.0" and "\tmaps/wc3maps512/lakeside.map\t" in first[1]
    grid, scen = load_pair(path)  # problems on water are not "on a blocked cell"
    assert scen.map_name == grid.name == "lakeside" and len(scen) == 27
    assert np.all(scen.precision == 0.005)
    assert scen.positions().tolist() == list(range(27))
    assert grid.on_water(scen.start).sum() == 3 and (grid.on_water(scen.start) == grid.on_water(scen.goal)).all()
    part = scen.take(np.array([3, 26]))
    assert part.positions().tolist() == [3, 26] and part.precision.tolist() == [0.005, 0.005]


@pytest.mark.parametrize("header", ["version 1", "version 1.0", "version 1.00", "version  1.0 "])
def test_version_headers_accepted(tmp_path, header):
    scen = read_scen(write(tmp_path, "tiny.map.scen", SCEN_TEXT.replace("version 1", header, 1)))
    assert len(scen) == 2


@pytest.mark.parametrize("header", ["version 2", "version 1.1", "version 2.0", "version", "version 1.0 beta",
                                    "Version 1.0", "version 01"])
def test_other_versions_refused(tmp_path, header):
    expect_error(read_scen, write(tmp_path, "bad.map.scen", SCEN_TEXT.replace("version 1", header, 1)), 1,
                 "expected 'version 1' (or 'version 1.0')")


def test_listed_precision_per_line(tmp_path):
    text = ("version 1.0\n" + scen_line(length="5.24") + "\n" + scen_line(length="5.24264069") + "\n"
            + scen_line(length="5") + "\n" + scen_line(length="1.5e1") + "\n")
    scen = read_scen(write(tmp_path, "tiny.map.scen", text))
    assert scen.precision.tolist() == pytest.approx([0.005, 5e-9, 0.5, 0.5])
    write_scen(tmp_path / "out.map.scen", scen)  # written back with the digits it was read with
    assert [ln.rsplit("\t", 1)[1] for ln in (tmp_path / "out.map.scen").read_text().splitlines()[1:]] == [
        "5.24", "5.24264069", "5", "15"]


LEGACY_PAIR_CASES = {  # line: which (x, y) fields change to what
    "start on @": (2, {4: "0", 5: "6"}, "start (x=0, y=6) is on a blocked cell"),
    "goal on O": (3, {6: "9", 7: "1"}, "goal (x=9, y=1) is on a blocked cell"),
    "goal on T": (4, {6: "1", 7: "1"}, "goal (x=1, y=1) is on a blocked cell"),
}


@pytest.mark.parametrize("case", sorted(LEGACY_PAIR_CASES))
def test_bad_legacy_pair_names_file_and_line(legacy_maps, case):
    lineno, change, fragment = LEGACY_PAIR_CASES[case]
    path = legacy_maps / "wc3maps512" / "lakeside.map.scen"
    lines = path.read_text().splitlines()
    fields = lines[lineno - 1].split("\t")
    for i, value in change.items():
        fields[i] = value
    lines[lineno - 1] = "\t".join(fields)
    path.write_text("\n".join(lines) + "\n")
    expect_error(load_pair, path, lineno, fragment)


def test_bad_legacy_field_count(legacy_maps):
    path = legacy_maps / "bgmaps" / "AR0000SR.map.scen"
    lines = path.read_text().splitlines()
    lines[5] = lines[5].rsplit("\t", 1)[0]
    path.write_text("\n".join(lines) + "\n")
    expect_error(read_scen, path, 6, "expected 9 fields, found 8")


def test_water_map_round_trip(legacy_maps, tmp_path):
    grid, scen = load_pair(legacy_maps / "wc3maps512" / "lakeside.map.scen")
    write_map(tmp_path / "lakeside.map", grid)
    write_scen(tmp_path / "lakeside.map.scen", scen)
    back, scen2 = load_pair(tmp_path / "lakeside.map.scen")
    np.testing.assert_array_equal(back.water, grid.water)
    np.testing.assert_array_equal(back.blocked, grid.blocked)
    assert back.fingerprint() == grid.fingerprint() != GridMap("lakeside", grid.blocked).fingerprint()
    np.testing.assert_array_equal(scen2.optimal, scen.optimal)
    np.testing.assert_array_equal(scen2.precision, scen.precision)


def test_water_must_be_blocked_for_the_simulator():
    from jaxnav.errors import InputError

    with pytest.raises(InputError, match="water must be a bool"):
        GridMap("x", np.zeros((2, 2), bool), water=np.ones((2, 2), bool))
    with pytest.raises(InputError, match="water must be a bool"):
        GridMap("x", np.ones((2, 2), bool), water=np.ones((2, 3), bool))
    assert GridMap("x", np.ones((2, 2), bool), water=np.eye(2, dtype=bool)).impassable().tolist() == [[False, True],
                                                                                                   [True, False]]
