"""Moving AI ``.map`` and ``.map.scen`` files: read, validate, write.

Files speak ``(x, y) = (column, row)``; everything inside jaxnav speaks ``(row, col)``.
The conversion happens here and nowhere else. Every malformed file raises
:class:`~jaxnav.errors.MapFormatError` naming the file and the line.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from jaxnav.errors import MapFormatError
from jaxnav.fileio import atomic_write_text

PASSABLE = frozenset(".GS")
BLOCKED = frozenset("@OTW")

# byte -> 0 passable, 1 blocked, 2 unknown
_LUT = np.full(256, 2, dtype=np.uint8)
for _ch in PASSABLE:
    _LUT[ord(_ch)] = 0
for _ch in BLOCKED:
    _LUT[ord(_ch)] = 1


@dataclasses.dataclass(frozen=True, eq=False)
class GridMap:
    """One grid map. ``blocked``: bool[H, W], True where a cell cannot be entered."""

    name: str  # base name without ".map", e.g. "maze512-4-0"
    blocked: np.ndarray  # bool[H, W]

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
        return h.hexdigest()[:16]


@dataclasses.dataclass(frozen=True, eq=False)
class Scenarios:
    """The problems of one ``.map.scen`` file, as arrays in (row, col) order.

    ``start`` and ``goal``: i32[N, 2] as (row, col); ``optimal``: f64[N];
    ``bucket``: i32[N]; ``lines``: i32[N], the 1-based line of each problem in its file.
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
        )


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
    bad = np.argwhere(codes == 2)
    if bad.size:
        r, c = (int(v) for v in bad[0])
        raise MapFormatError(path, 5 + r, f"unknown map character {chr(grid[r, c])!r} at x={c}")
    return GridMap(name=map_base_name(path.name), blocked=codes.astype(bool))


def format_map(grid: GridMap) -> str:
    """The Moving AI text of ``grid`` (``.`` passable, ``@`` blocked)."""
    chars = np.where(grid.blocked, ord("@"), ord(".")).astype(np.uint8)
    body = "\n".join(row.tobytes().decode("ascii") for row in chars)
    return f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n{body}\n"


def write_map(path: str | Path, grid: GridMap) -> None:
    """Write ``grid`` as a Moving AI ``.map`` file, atomically."""
    atomic_write_text(path, format_map(grid))


def read_scen(path: str | Path, grid: GridMap | None = None) -> Scenarios:
    """Read and validate a ``.map.scen`` file; with ``grid``, also check each problem against it
    (map name by base name, size, start and goal inside the map on passable cells)."""
    path = Path(path)
    lines = _read_lines(path)
    if not lines or lines[0].split() != ["version", "1"]:
        got = lines[0].strip() if lines else ""
        raise MapFormatError(path, 1, f"expected 'version 1', got {got!r}")
    buckets, starts, goals, optimal, linenos = [], [], [], [], []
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
    )
    if grid is not None:
        check_scen_against_map(scen, grid)
    return scen


def check_scen_against_map(scen: Scenarios, grid: GridMap) -> None:
    """Raise :class:`MapFormatError` on the first problem that does not fit ``grid``."""
    path = scen.path or f"{scen.map_name}.map.scen"
    if scen.map_name != grid.name:
        raise MapFormatError(path, int(scen.lines[0]), f"scenarios are for map {scen.map_name!r}, not {grid.name!r}")
    if (scen.height, scen.width) != (grid.height, grid.width):
        raise MapFormatError(path, int(scen.lines[0]),
                             f"map size {scen.width}x{scen.height} but {grid.name}.map is {grid.width}x{grid.height}")
    for label, cells in (("start", scen.start), ("goal", scen.goal)):
        bad = np.flatnonzero(grid.blocked[cells[:, 0], cells[:, 1]])
        if bad.size:
            j = int(bad[0])
            raise MapFormatError(path, int(scen.lines[j]),
                                 f"{label} (x={cells[j, 1]}, y={cells[j, 0]}) is on a blocked cell")


def format_scen(scen: Scenarios, map_field: str | None = None) -> str:
    """The Moving AI text of ``scen``; ``map_field`` defaults to ``NAME.map``."""
    field = map_field or f"{scen.map_name}.map"
    out = ["version 1"]
    for b, (sr, sc), (gr, gc), length in zip(scen.bucket, scen.start, scen.goal, scen.optimal):
        out.append(f"{b}\t{field}\t{scen.width}\t{scen.height}\t{sc}\t{sr}\t{gc}\t{gr}\t{length:.8f}")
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


def load_pair(scen_path: str | Path) -> tuple[GridMap, Scenarios]:
    """Read a scenario file and the map beside it, checked against each other."""
    scen_path = Path(scen_path)
    map_path = map_path_for_scen(scen_path)
    if not map_path.exists():
        raise MapFormatError(scen_path, None, f"no map file {map_path.name} beside it")
    grid = read_map(map_path)
    return grid, read_scen(scen_path, grid)


def find_scenario_files(folder: str | Path) -> list[Path]:
    """All ``*.map.scen`` files under ``folder`` (recursively), sorted by path."""
    folder = Path(folder)
    if not folder.is_dir():
        from jaxnav.errors import JaxnavError

        raise JaxnavError(f"{folder}: no such folder")
    return sorted(Path(root) / f for root, _, files in os.walk(folder) for f in files if f.endswith(".map.scen"))
