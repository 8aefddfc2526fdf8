"""Moving AI ``.map`` and ``.map.scen`` files: read, validate, write.

Files speak ``(x, y) = (column, row)``; everything inside jaxnav speaks ``(row, col)``.
The conversion happens here and nowhere else. Every malformed file raises
:class:`~jaxnav.errors.MapFormatError` naming the file and the line.

Terrain, as the format defines it: ``.`` and ``G`` passable, ``S`` swamp (passable from regular terrain,
so ordinary land here), ``W`` water (traversable, but not passable from terrain: a move is legal only
between water cells), ``@``, ``O`` and ``T`` blocked. Two passable classes, *land* (``.GS``) and *water*
(``W``); a move, and for a diagonal both cells beside it, stays in the class it starts in. The simulator
models land only: :attr:`GridMap.blocked` is True on water too, and :attr:`GridMap.water` says where it is
(:func:`class_blocked` is the blocked grid of each class, ``docs/astar.md``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from pathlib import Path

import numpy as np

from jaxnav.errors import InputError, MapFormatError
from jaxnav.fileio import atomic_write_text

LAND = frozenset(".GS")  # passable terrain (S: swamp, passable from regular terrain)
WATER = frozenset("W")  # traversable, but not passable from land
BLOCKED = frozenset("@OT")  # out of bounds and trees
PASSABLE = LAND  # what the simulator can move on

# byte -> 0 land, 1 blocked, 2 water, 3 unknown
_LAND, _BLOCKED, _WATER, _UNKNOWN = 0, 1, 2, 3
_LUT = np.full(256, _UNKNOWN, dtype=np.uint8)
for _chars, _code in ((LAND, _LAND), (BLOCKED, _BLOCKED), (WATER, _WATER)):
    for _ch in _chars:
        _LUT[ord(_ch)] = _code

_VERSION = re.compile(r"1(\.0+)?")  # "version x.x", describing 1.0, the trailing 0 optional


@dataclasses.dataclass(frozen=True, eq=False)
class GridMap:
    """One grid map. ``blocked``: bool[H, W], True where the simulator cannot enter a cell (water included);
    ``water``: bool[H, W], True on the file's ``W`` cells, or None when it has none."""

    name: str  # base name without ".map", e.g. "maze512-4-0"
    blocked: np.ndarray  # bool[H, W]
    water: np.ndarray | None = None  # bool[H, W] (water cells are blocked too), or None

    def __post_init__(self):
        if self.water is not None and (self.water.shape != self.blocked.shape or (self.water & ~self.blocked).any()):
            raise InputError(f"map {self.name}: water must be a bool[H, W] inside blocked")

    @property
    def height(self) -> int:
        return int(self.blocked.shape[0])

    @property
    def width(self) -> int:
        return int(self.blocked.shape[1])

    def fingerprint(self) -> str:
        """A content hash of the grid (shape and cells), for cache keys."""
        import hashlib

        h = hashlib.sha256()
        h.update(f"{self.height}x{self.width}:".encode())
        h.update(np.packbits(self.blocked).tobytes())
        if self.water is not None:  # a map without water keeps the fingerprint it always had
            h.update(b"water:" + np.packbits(self.water).tobytes())
        return h.hexdigest()[:16]

    def impassable(self) -> np.ndarray:
        """bool[H, W]: cells of no passable class (``@``, ``O``, ``T``)."""
        return self.blocked if self.water is None else self.blocked & ~self.water

    def on_water(self, cells) -> np.ndarray:
        """bool[N]: which of ``cells`` (i32[N, 2], (row, col)) are water."""
        cells = np.asarray(cells).reshape(-1, 2)
        if self.water is None:
            return np.zeros(len(cells), bool)
        return self.water[cells[:, 0], cells[:, 1]]


def class_blocked(grid: GridMap, water: bool) -> np.ndarray:
    """bool[H, W]: the blocked grid of one terrain class, for A* and distance fields: land (``water=False``,
    :attr:`GridMap.blocked`, water blocked) or water (every cell but the water ones blocked)."""
    if not water:
        return grid.blocked
    if grid.water is None:
        return np.ones_like(grid.blocked)
    return ~grid.water


@dataclasses.dataclass(frozen=True, eq=False)
class Scenarios:
    """The problems of one ``.map.scen`` file, as arrays in (row, col) order.

    ``start`` and ``goal``: i32[N, 2] as (row, col); ``optimal``: f64[N];
    ``bucket``: i32[N]; ``lines``: i32[N], the 1-based line of each problem in its file;
    ``precision``: f64[N], half a unit of the last digit each length was written with (None: exact);
    ``order``: i32[N], each problem's 0-based position among the problems of its file (None: 0..N-1).
    """

    map_name: str  # base name of the map, without folder and without ".map"
    height: int
    width: int
    bucket: np.ndarray  # i32[N]
    start: np.ndarray  # i32[N, 2] (row, col)
    goal: np.ndarray  # i32[N, 2] (row, col)
    optimal: np.ndarray  # f64[N]
    lines: np.ndarray  # i32[N]
    path: str | None = None
    precision: np.ndarray | None = None  # f64[N]: 0.5 * 10**-decimals of each listed length
    order: np.ndarray | None = None  # i32[N]: position among the file's problems (kept by take)

    def __len__(self) -> int:
        return int(self.bucket.shape[0])

    def take(self, index) -> Scenarios:
        """The problems at ``index`` (an int array or slice), as a new :class:`Scenarios`."""
        return dataclasses.replace(
            self,
            bucket=self.bucket[index],
            start=self.start[index],
            goal=self.goal[index],
            optimal=self.optimal[index],
            lines=self.lines[index],
            precision=None if self.precision is None else self.precision[index],
            order=self.positions()[index],
        )

    def positions(self) -> np.ndarray:
        """i32[N]: each problem's 0-based position among the problems of its file."""
        return np.arange(len(self), dtype=np.int32) if self.order is None else self.order


def map_base_name(field: str) -> str:
    """``maps/random/random512-25-0.map`` -> ``random512-25-0``."""
    base = field.replace("\\", "/").rsplit("/", 1)[-1]
    return base[:-4] if base.endswith(".map") else base


def _read_lines(path: Path) -> list[str]:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MapFormatError(path, None, "file not found") from None
    except IsADirectoryError:
        raise MapFormatError(path, None, "is a folder, not a file") from None
    except OSError as err:
        raise MapFormatError(path, None, f"cannot read: {err.strerror}") from None
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise MapFormatError(path, line, "non-ASCII byte in file") from None
    # Only "\n" (or "\r\n") ends a line: str.splitlines would also split on form feeds and
    # other control characters, turning them into extra rows instead of unknown characters.
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return [line[:-1] if line.endswith("\r") else line for line in lines]


def _header_int(path: Path, lines: list[str], index: int, key: str) -> int:
    if index >= len(lines):
        raise MapFormatError(path, index + 1, f"expected '{key} N', file ended")
    parts = lines[index].split()
    if len(parts) != 2 or parts[0] != key:
        raise MapFormatError(path, index + 1, f"expected '{key} N', got {lines[index].strip()!r}")
    try:
        value = int(parts[1])
    except ValueError:
        raise MapFormatError(path, index + 1, f"{key} {parts[1]!r} is not an integer") from None
    if value <= 0:
        raise MapFormatError(path, index + 1, f"{key} must be positive, got {value}")
    return value


def read_map(path: str | Path) -> GridMap:
    """Read and validate a Moving AI ``.map`` file."""
    path = Path(path)
    lines = _read_lines(path)
    if not lines or lines[0].split() != ["type", "octile"]:
        got = lines[0].strip() if lines else ""
        raise MapFormatError(path, 1, f"expected 'type octile', got {got!r}")
    height = _header_int(path, lines, 1, "height")
    width = _header_int(path, lines, 2, "width")
    if len(lines) < 4 or lines[3].strip() != "map":
        got = lines[3].strip() if len(lines) > 3 else "end of file"
        raise MapFormatError(path, 4, f"expected 'map', got {got!r}")
    rows = lines[4:]
    while rows and not rows[-1].strip():  # tolerate trailing blank lines
        rows.pop()
    if len(rows) != height:
        raise MapFormatError(path, 4 + min(len(rows), height) + 1,
                             f"expected {height} map rows (height {height}), found {len(rows)}")
    for i, row in enumerate(rows):
        if len(row) != width:
            raise MapFormatError(path, 5 + i, f"row has {len(row)} cells, expected width {width}")
    grid = np.frombuffer("".join(rows).encode("ascii"), dtype=np.uint8).reshape(height, width)
    codes = _LUT[grid]
    bad = np.argwhere(codes == _UNKNOWN)
    if bad.size:
        r, c = (int(v) for v in bad[0])
        raise MapFormatError(path, 5 + r, f"unknown map character {chr(grid[r, c])!r} at x={c}")
    water = codes == _WATER
    return GridMap(name=map_base_name(path.name), blocked=codes != _LAND, water=water if water.any() else None)


def format_map(grid: GridMap) -> str:
    """The Moving AI text of ``grid`` (``.`` passable, ``W`` water, ``@`` blocked)."""
    chars = np.where(grid.blocked, ord("@"), ord(".")).astype(np.uint8)
    if grid.water is not None:
        chars[grid.water] = ord("W")
    body = "\n".join(row.tobytes().decode("ascii") for row in chars)
    return f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n{body}\n"


def write_map(path: str | Path, grid: GridMap) -> None:
    """Write ``grid`` as a Moving AI ``.map`` file, atomically."""
    atomic_write_text(path, format_map(grid))


def _half_unit(text: str) -> float:
    """Half a unit of the last digit ``text`` (a decimal number) was written with: ``"1.41"`` -> 0.005."""
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.partition(".")[2]) - (int(exponent) if exponent else 0)
    return 0.5 * 10.0 ** -decimals


def read_scen(path: str | Path, grid: GridMap | None = None) -> Scenarios:
    """Read and validate a ``.map.scen`` file (``version 1`` or ``version 1.0``); with ``grid``, also check each
    problem against it (map name by base name, size, start and goal inside the map on land or water)."""
    path = Path(path)
    lines = _read_lines(path)
    header = lines[0].split() if lines else []
    if len(header) != 2 or header[0] != "version" or not _VERSION.fullmatch(header[1]):
        got = lines[0].strip() if lines else ""
        raise MapFormatError(path, 1, f"expected 'version 1' (or 'version 1.0'), got {got!r}")
    buckets, starts, goals, optimal, precision, linenos = [], [], [], [], [], []
    map_name, height, width = None, None, None
    for i in range(1, len(lines)):
        raw = lines[i]
        if not raw.strip():
            continue
        lineno = i + 1
        fields = raw.split("\t") if "\t" in raw else raw.split()
        fields = [f.strip() for f in fields]
        if len(fields) != 9:
            raise MapFormatError(path, lineno, f"expected 9 fields, found {len(fields)}")
        try:
            bucket = int(fields[0])
            w, h = int(fields[2]), int(fields[3])
            sx, sy, gx, gy = (int(f) for f in fields[4:8])
        except ValueError:
            raise MapFormatError(path, lineno, "bucket, size and coordinates must be integers") from None
        try:
            length = float(fields[8])
        except ValueError:
            raise MapFormatError(path, lineno, f"optimal length {fields[8]!r} is not a number") from None
        if bucket < 0:
            raise MapFormatError(path, lineno, f"bucket {bucket} must be >= 0")
        if not math.isfinite(length) or length < 0:
            raise MapFormatError(path, lineno, f"optimal length {fields[8]!r} must be finite and >= 0")
        name = map_base_name(fields[1])
        if map_name is None:
            map_name, height, width = name, h, w
        elif name != map_name:
            raise MapFormatError(path, lineno, f"map {name!r} differs from {map_name!r} on earlier lines")
        elif (h, w) != (height, width):
            raise MapFormatError(path, lineno, f"map size {w}x{h} differs from {width}x{height} on earlier lines")
        if w <= 0 or h <= 0:
            raise MapFormatError(path, lineno, f"map size {w}x{h} must be positive")
        for label, x, y in (("start", sx, sy), ("goal", gx, gy)):
            if not (0 <= x < w and 0 <= y < h):
                raise MapFormatError(path, lineno, f"{label} ({x}, {y}) outside the {w}x{h} map")
        buckets.append(bucket)
        starts.append((sy, sx))
        goals.append((gy, gx))
        optimal.append(length)
        precision.append(_half_unit(fields[8]))
        linenos.append(lineno)
    if map_name is None:
        raise MapFormatError(path, len(lines), "no problems in scenario file")
    scen = Scenarios(
        map_name=map_name,
        height=int(height),
        width=int(width),
        bucket=np.asarray(buckets, dtype=np.int32),
        start=np.asarray(starts, dtype=np.int32).reshape(-1, 2),
        goal=np.asarray(goals, dtype=np.int32).reshape(-1, 2),
        optimal=np.asarray(optimal, dtype=np.float64),
        lines=np.asarray(linenos, dtype=np.int32),
        path=str(path),
        precision=np.asarray(precision, dtype=np.float64),
        order=np.arange(len(buckets), dtype=np.int32),
    )
    if grid is not None:
        check_scen_against_map(scen, grid)
    return scen


def check_scen_against_map(scen: Scenarios, grid: GridMap, cells: bool = True) -> None:
    """Raise :class:`MapFormatError` on the first problem that does not fit ``grid`` (wrong map, or, with
    ``cells``, a start or goal on ``@``, ``O`` or ``T``; water is a terrain of its own, not blocked here)."""
    path = scen.path or f"{scen.map_name}.map.scen"
    if scen.map_name != grid.name:
        raise MapFormatError(path, int(scen.lines[0]), f"scenarios are for map {scen.map_name!r}, not {grid.name!r}")
    if (scen.height, scen.width) != (grid.height, grid.width):
        raise MapFormatError(path, int(scen.lines[0]),
                             f"map size {scen.width}x{scen.height} but {grid.name}.map is {grid.width}x{grid.height}")
    if not cells:
        return
    impassable = grid.impassable()
    for label, cells in (("start", scen.start), ("goal", scen.goal)):
        bad = np.flatnonzero(impassable[cells[:, 0], cells[:, 1]])
        if bad.size:
            j = int(bad[0])
            raise MapFormatError(path, int(scen.lines[j]),
                                 f"{label} (x={cells[j, 1]}, y={cells[j, 0]}) is on a blocked cell")


def _decimals(scen: Scenarios) -> list[int]:
    """The decimals to write each length with: 8, or as many as it was read with (its ``precision``)."""
    if scen.precision is None:
        return [8] * len(scen)
    return [min(17, max(0, round(-math.log10(2.0 * p)))) for p in scen.precision.tolist()]


def format_scen(scen: Scenarios, map_field: str | None = None) -> str:
    """The Moving AI text of ``scen``; ``map_field`` defaults to ``NAME.map``; each length is written with
    the digits it was read with (8 decimals when made here)."""
    field = map_field or f"{scen.map_name}.map"
    out = ["version 1"]
    for b, (sr, sc), (gr, gc), length, decimals in zip(scen.bucket, scen.start, scen.goal, scen.optimal,
                                                       _decimals(scen)):
        out.append(f"{b}\t{field}\t{scen.width}\t{scen.height}\t{sc}\t{sr}\t{gc}\t{gr}\t{length:.{decimals}f}")
    return "\n".join(out) + "\n"


def write_scen(path: str | Path, scen: Scenarios, map_field: str | None = None) -> None:
    """Write ``scen`` as a ``.map.scen`` file, atomically."""
    atomic_write_text(path, format_scen(scen, map_field))


def map_path_for_scen(scen_path: str | Path) -> Path:
    """The ``.map`` beside a scenario file: ``X.map.scen`` -> ``X.map``."""
    scen_path = Path(scen_path)
    name = scen_path.name
    if name.endswith(".map.scen"):
        return scen_path.with_name(name[: -len(".scen")])
    if name.endswith(".scen"):
        return scen_path.with_name(name[: -len(".scen")] + ".map")
    raise MapFormatError(scen_path, None, "a scenario file's name must end in .map.scen")


def load_pair(scen_path: str | Path, keep_blocked: bool = False) -> tuple[GridMap, Scenarios]:
    """Read a scenario file and the map beside it, checked against each other: a problem that starts or ends on a
    blocked cell (``@``, ``O``, ``T``) is a :class:`MapFormatError` naming its line, or, with ``keep_blocked``,
    kept for :func:`passable_only` to leave out (the map's name and size are checked either way)."""
    scen_path = Path(scen_path)
    map_path = map_path_for_scen(scen_path)
    if not map_path.exists():
        raise MapFormatError(scen_path, None, f"no map file {map_path.name} beside it")
    grid = read_map(map_path)
    if not keep_blocked:
        return grid, read_scen(scen_path, grid)
    scen = read_scen(scen_path)
    check_scen_against_map(scen, grid, cells=False)
    return grid, scen


def on_blocked(grid: GridMap, scen: Scenarios) -> np.ndarray:
    """bool[N]: which problems of ``scen`` start or end on a blocked cell of ``grid`` (``@``, ``O``, ``T``; not
    water). The benchmark's earlier release (``version 1.0``, Warcraft III maps) lists some on trees."""
    impassable = grid.impassable()
    return impassable[scen.start[:, 0], scen.start[:, 1]] | impassable[scen.goal[:, 0], scen.goal[:, 1]]


def passable_only(grid: GridMap, scen: Scenarios) -> Scenarios:
    """The problems of ``scen`` that neither start nor end on a blocked cell of ``grid`` (:func:`on_blocked`;
    ``scen`` itself when there are none; ``len(scen) - len(result)`` were left out, the first at line
    ``scen.lines[np.flatnonzero(on_blocked(grid, scen))[0]]``)."""
    bad = on_blocked(grid, scen)
    return scen.take(np.flatnonzero(~bad)) if bad.any() else scen


def land_only(grid: GridMap, scen: Scenarios) -> Scenarios:
    """The problems of ``scen`` the simulator models: those that neither start nor end on ``grid``'s water
    (``scen`` itself when there are none on water; ``len(scen) - len(result)`` were left out)."""
    wet = grid.on_water(scen.start) | grid.on_water(scen.goal)
    return scen.take(np.flatnonzero(~wet)) if wet.any() else scen


def find_scenario_files(folder: str | Path) -> list[Path]:
    """All ``*.map.scen`` files under ``folder`` (recursively), sorted by path."""
    folder = Path(folder)
    if not folder.is_dir():
        from jaxnav.errors import JaxnavError

        raise JaxnavError(f"{folder}: no such folder")
    return sorted(Path(root) / f for root, _, files in os.walk(folder) for f in files if f.endswith(".map.scen"))
