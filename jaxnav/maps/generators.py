"""Seeded generators of Moving AI-like maps and their ``.map.scen`` files: the embedded
default data set, so nothing has to be downloaded to run the project.

**Mazes** (``maze512-W-N``) follow the structure of the benchmark's mazes (measured on all
21 of them, see ``benchmarks/README.md``): a lattice of ``(W + 1)``-cell pitch whose lines
are walls one cell thick (row 0 and column 0 included, every lattice point blocked), boxes
of ``W x W`` free cells, and a *perfect* maze (a spanning tree: every free cell reachable,
no loops, no open areas) carved by opening whole ``W``-cell wall segments between
neighbouring boxes. The lattice is cut off at the map's bottom and right edge, so the
last box row and column are partial (a strip 1..W cells wide) with no outer wall there.
The tree is grown like HOG2's ``MakeMaze`` (the benchmark's generator): a growing-tree
list in which 9 of 10 steps extend the newest box (depth first) and 1 of 10 a random box
biased to the list's end, each step trying one random direction and falling through the
fixed order N, S, E, W. This reproduces the real mazes' free fraction, dead-end share and
horizontal bias.

**Random maps** (``random512-P-N``) block exactly ``floor(H * W * P / 100)`` distinct cells
drawn uniformly (the border is not special), then fill every free region outside the
largest connected one (the real files mark those ``T``), so all free cells are mutually
reachable. Moves in jaxnav never cut corners, so connectivity is 4-connectivity.

**Scenarios** are bucketed like the benchmark's: ``bucket = floor(length / 4)``, 10
problems per bucket, start and goal distinct passable cells, optimal lengths from our own
goal distance fields (:func:`jaxnav.planning.optimal.distance_field`). Buckets ``0 .. max_bucket``
(default 99, lengths below 400) are filled; a bucket no pair of cells can reach stays
short after a bounded number of goals.

**Game-like maps** (``rooms``, ``caves``, ``open``) come from :mod:`jaxnav.maps.gamelike`;
:data:`GENERATORS` maps every kind to its ``(height, width, param, rng)`` generator.

Every map draws from its own ``numpy.random.default_rng((seed, kind, param, index))``
stream, so a map is a function of its name and the seed alone.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import warnings
from pathlib import Path

import numpy as np

from jaxnav.errors import CacheWarning, JaxnavError
from jaxnav.fileio import atomic_write_text, cache_dir
from jaxnav.maps import gamelike
from jaxnav.maps.mapio import GridMap, Scenarios, write_map, write_scen
from jaxnav.maps.regions import fill_unreachable, largest_region  # noqa: F401  (part of this module's API)
from jaxnav.progress import progress_bar

GENERATOR_VERSION = 1  # bump when any generator's output changes for the same seed
MAP_KINDS = ("maze", "random", *gamelike.GENERATORS)  # game-like kinds: jaxnav.maps.gamelike
_KIND_ID = {"maze": 1, "random": 2, "rooms": 3, "caves": 4, "open": 5}
DEFAULT_PARAMS = {"maze": 4, "random": 25, **gamelike.DEFAULT_PARAMS}
BUCKET_WIDTH = 4.0  # bucket = floor(length / BUCKET_WIDTH), as in the benchmark
PER_BUCKET = 10
DEFAULT_MAX_BUCKET = 99  # lengths below 400: the paper's limit of 300 with room to spare
DEFAULT_SEED = 2012  # the seed of the embedded default data set

# HOG2 MakeMaze directions, in its fall-through order: N, S, E, W as (drow, dcol)
_TREE_DIRS = np.array([[-1, 0], [1, 0], [0, 1], [0, -1]], dtype=np.int64)


# ---------------------------------------------------------------------------- mazes


def maze_lattice_shape(height: int, width: int, corridor: int) -> tuple[int, int]:
    """The number of box rows and columns of a maze: boxes start at ``i * (W + 1) + 1 < H``."""
    pitch = corridor + 1
    return -(-(height - 1) // pitch), -(-(width - 1) // pitch)


def grow_tree(rows: int, cols: int, rng: np.random.Generator,
              p_newest: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    """A spanning tree of the ``rows x cols`` box lattice, grown as HOG2's ``MakeMaze`` does.

    Returns ``(east, south)``: bool[rows, cols - 1] (box ``(i, j)`` opens to ``(i, j + 1)``)
    and bool[rows - 1, cols] (box ``(i, j)`` opens to ``(i + 1, j)``).
    """
    east = np.zeros((rows, max(cols - 1, 0)), dtype=bool)
    south = np.zeros((max(rows - 1, 0), cols), dtype=bool)
    stride = cols + 2  # a padded flat grid: the frame counts as visited
    visited = bytearray(b"\x01" * stride) + (b"\x01" + b"\x00" * cols + b"\x01") * rows + bytearray(b"\x01" * stride)
    offsets = [int(dr) * stride + int(dc) for dr, dc in _TREE_DIRS]  # N, S, E, W
    start = (rows // 2, cols // 2)
    active = [(start[0] + 1) * stride + start[1] + 1]  # flat padded indices of the growing list
    visited[active[0]] = 1
    chunk = 4 * rows * cols + 64
    while active:
        # random numbers in chunks: the stream is a pure function of the seed
        u_pick = rng.random(chunk).tolist()
        u_index = rng.random(chunk).tolist()
        u_dir = rng.integers(0, 4, chunk).tolist()
        for t in range(chunk):
            n = len(active)
            if n == 0:
                break
            if u_pick[t] < p_newest:
                val = n - 1
            else:  # HOG2: (random() % (3n/2) + n/2) % n, favouring the newer half
                val = (int(u_index[t] * max(1, (3 * n) // 2)) + n // 2) % n
            cell = active[val]
            for d in range(u_dir[t], 4):  # fall through N, S, E, W until one carves
                nxt = cell + offsets[d]
                if not visited[nxt]:
                    visited[nxt] = 1
                    r, c = divmod(cell, stride)
                    if d == 0:
                        south[r - 2, c - 1] = True
                    elif d == 1:
                        south[r - 1, c - 1] = True
                    elif d == 2:
                        east[r - 1, c - 1] = True
                    else:
                        east[r - 1, c - 2] = True
                    active.append(nxt)
                    break
            if visited[cell - stride] and visited[cell + stride] and visited[cell - 1] and visited[cell + 1]:
                active[val] = active[-1]
                active.pop()
    return east, south


def render_maze(height: int, width: int, corridor: int, east: np.ndarray, south: np.ndarray) -> np.ndarray:
    """bool[H, W]: the walls of a lattice maze with the given open box connections."""
    pitch = corridor + 1
    r, c = np.arange(height), np.arange(width)
    wall_r, wall_c = r % pitch == 0, c % pitch == 0
    blocked = wall_r[:, None] | wall_c[None, :]
    box_r, box_c = r[~wall_r], c[~wall_c]  # rows / columns inside boxes
    seg_c = c[wall_c & (c > 0) & (c + 1 < width)]  # vertical wall columns between two boxes
    if seg_c.size and box_r.size:
        blocked[np.ix_(box_r, seg_c)] = ~east[box_r // pitch][:, seg_c // pitch - 1]
    seg_r = r[wall_r & (r > 0) & (r + 1 < height)]
    if seg_r.size and box_c.size:
        blocked[np.ix_(seg_r, box_c)] = ~south[seg_r // pitch - 1][:, box_c // pitch]
    return blocked


def maze_grid(height: int, width: int, corridor: int, rng: np.random.Generator) -> np.ndarray:
    """bool[H, W]: a perfect maze with corridors ``corridor`` cells wide, walls 1 cell thick."""
    if corridor < 1:
        raise JaxnavError(f"maze corridor width must be >= 1, got {corridor}")
    if min(height, width) < corridor + 2:
        raise JaxnavError(f"a {height}x{width} map is too small for corridor width {corridor}")
    rows, cols = maze_lattice_shape(height, width, corridor)
    east, south = grow_tree(rows, cols, rng)
    return render_maze(height, width, corridor, east, south)


# ---------------------------------------------------------------------------- random maps


def random_obstacles(height: int, width: int, fill_percent: int, rng: np.random.Generator) -> np.ndarray:
    """bool[H, W] with exactly ``floor(H * W * P / 100)`` distinct cells blocked, uniformly."""
    if not 0 <= fill_percent < 100:
        raise JaxnavError(f"random fill must be a percentage in 0..99, got {fill_percent}")
    total = height * width * fill_percent // 100
    blocked = np.zeros(height * width, dtype=bool)
    blocked[rng.choice(height * width, size=total, replace=False)] = True
    return blocked.reshape(height, width)


def random_grid(height: int, width: int, fill_percent: int, rng: np.random.Generator) -> np.ndarray:
    """bool[H, W]: a random map, P% obstacles plus the free cells cut off from the main region."""
    return fill_unreachable(random_obstacles(height, width, fill_percent, rng))


# kind -> bool[H, W] generator ``(height, width, param, rng)``
GENERATORS = {"maze": maze_grid, "random": random_grid, **gamelike.GENERATORS}


# ---------------------------------------------------------------------------- scenarios


def make_scenarios(blocked: np.ndarray, name: str, rng: np.random.Generator,
                   max_bucket: int = DEFAULT_MAX_BUCKET, per_bucket: int = PER_BUCKET,
                   per_goal: int = 10, max_goals: int | None = None) -> Scenarios:
    """Benchmark-style problems: ``per_bucket`` per bucket ``0 .. max_bucket``, sorted by bucket.

    Each goal drawn gives one distance field (:func:`jaxnav.planning.optimal.distance_field`), i.e.
    the optimal length from every cell at once; up to ``per_goal`` of the still-short
    buckets it reaches (drawn at random) then take one random start each, so a map's
    problems spread over about ``(max_bucket + 1) * per_bucket / per_goal`` goals. Goals are
    drawn until every bucket is full or ``max_goals`` goals were used (default: twice the
    goals needed, plus 50).
    """
    from jaxnav.planning.optimal import distance_field

    height, width = blocked.shape
    free = np.flatnonzero(~blocked.ravel())
    if free.size < 2:
        raise JaxnavError(f"{name}: a map needs two free cells for a scenario")
    nb = max_bucket + 1
    if max_goals is None:
        max_goals = 2 * -(-nb * per_bucket // per_goal) + 50
    chosen: list[list[tuple[int, int, float]]] = [[] for _ in range(nb)]  # per bucket: (start, goal, length)
    for _ in range(max_goals):
        if all(len(b) >= per_bucket for b in chosen):
            break
        goal = int(free[rng.integers(free.size)])
        field = distance_field(blocked, (goal // width, goal % width)).ravel()
        cells = np.flatnonzero((field > 0) & (field < BUCKET_WIDTH * nb))  # inf fails too
        bucket = np.floor(field[cells] / BUCKET_WIDTH).astype(np.int64)
        counts = np.bincount(bucket, minlength=nb)[:nb]
        have = np.array([len(b) for b in chosen])
        open_ = np.flatnonzero((counts > 0) & (have < per_bucket))
        for b in np.sort(rng.permutation(open_)[:per_goal]).tolist():
            members = cells[bucket == b]
            start = int(members[rng.integers(members.size)])
            chosen[b].append((start, goal, float(field[start])))
    rows = [(b, s, g, length) for b in range(nb) for s, g, length in chosen[b]]
    if not rows:
        raise JaxnavError(f"{name}: no two connected free cells to make a scenario from")
    bucket = np.array([r[0] for r in rows], dtype=np.int32)
    start = np.array([divmod(r[1], width) for r in rows], dtype=np.int32)
    goal = np.array([divmod(r[2], width) for r in rows], dtype=np.int32)
    optimal = np.array([r[3] for r in rows], dtype=np.float64)
    return Scenarios(map_name=name, height=height, width=width, bucket=bucket, start=start,
                     goal=goal, optimal=optimal, lines=np.arange(2, len(rows) + 2, dtype=np.int32))


# ---------------------------------------------------------------------------- named maps


@dataclasses.dataclass(frozen=True)
class MapSpec:
    """One generated map: ``kind`` "maze" (``param`` = corridor width), "random" (fill %) or a game-like kind.

    Game-like kinds (:mod:`jaxnav.maps.gamelike`): "rooms" (widest usual door), "caves"
    (initial fill %), "open" (obstacle density %).
    """

    kind: str
    param: int
    index: int
    size: int = 512

    @property
    def name(self) -> str:
        """The benchmark-style name, e.g. ``maze512-4-0`` or ``random512-25-3``."""
        return f"{self.kind}{self.size}-{self.param}-{self.index}"

    def rng(self, seed: int) -> np.random.Generator:
        """This map's own random stream."""
        return np.random.default_rng((int(seed), _KIND_ID[self.kind], self.param, self.index, self.size))


def generate_grid(spec: MapSpec, seed: int) -> GridMap:
    """The map of ``spec`` from ``seed`` (deterministic)."""
    generator = GENERATORS.get(spec.kind)
    if generator is None:
        raise JaxnavError(f"unknown map kind {spec.kind!r} (choose from {', '.join(MAP_KINDS)})")
    return GridMap(name=spec.name, blocked=generator(spec.size, spec.size, spec.param, spec.rng(seed)))


def generate_pair(spec: MapSpec, seed: int, max_bucket: int = DEFAULT_MAX_BUCKET) -> tuple[GridMap, Scenarios]:
    """The map of ``spec`` and its scenarios (the scenarios use a stream of their own)."""
    grid = generate_grid(spec, seed)
    scen_rng = np.random.default_rng((int(seed), _KIND_ID[spec.kind], spec.param, spec.index, spec.size, 1))
    return grid, make_scenarios(grid.blocked, grid.name, scen_rng, max_bucket=max_bucket)


def write_pair(folder: str | Path, grid: GridMap, scen: Scenarios) -> Path:
    """Write ``NAME.map`` and ``NAME.map.scen`` into ``folder``; returns the scenario path."""
    folder = Path(folder)
    write_map(folder / f"{grid.name}.map", grid)
    scen_path = folder / f"{grid.name}.map.scen"
    write_scen(scen_path, scen)
    return scen_path


# ---------------------------------------------------------------------------- default data set

# The embedded default data set: the paper's training categories (maze-4, maze-2,
# random-25, random-40), three other maps of them for validation, and its test
# categories maze-8 and random-25 with indices (hence seeds) never used for training.
DEFAULT_SPLITS: dict[str, tuple[MapSpec, ...]] = {
    "train": (MapSpec("maze", 4, 0), MapSpec("maze", 4, 1), MapSpec("maze", 2, 0),
              MapSpec("random", 25, 0), MapSpec("random", 40, 0)),
    "val": (MapSpec("maze", 4, 2), MapSpec("maze", 2, 1), MapSpec("random", 25, 1)),
    "test": tuple(MapSpec("maze", 8, i) for i in range(10))
    + tuple(MapSpec("random", 25, 10 + i) for i in range(10)),
}


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def default_maps_folder(root: str | Path | None = None) -> Path:
    """Where the default maps live: ``<cache>/maps/v<GENERATOR_VERSION>-seed<DEFAULT_SEED>``."""
    return cache_dir(root) / "maps" / f"v{GENERATOR_VERSION}-seed{DEFAULT_SEED}"


def _pair_ok(folder: Path, name: str, manifest: dict) -> bool:
    entry = manifest.get(name)
    if not entry:
        return False
    for suffix in (".map", ".map.scen"):
        path = folder / f"{name}{suffix}"
        try:
            if _sha256(path) != entry.get(suffix):
                warnings.warn(f"{path}: content does not match its manifest checksum; regenerating",
                              CacheWarning, stacklevel=3)
                return False
        except FileNotFoundError:
            return False
    return True


def default_maps(root: str | Path | None = None, splits=("train", "val", "test"),
                 progress: bool = False) -> dict[str, list[Path]]:
    """The scenario files of the embedded default data set, generated once into the cache.

    ``root`` overrides the cache folder (else ``$JAXNAV_CACHE``, else the user cache);
    ``splits``: any of "train", "val", "test". Returns split -> sorted ``.map.scen`` paths.
    Files are checked against a manifest of checksums; a missing or changed pair is
    regenerated (deterministically from :data:`DEFAULT_SEED`).
    """
    folder = default_maps_folder(root)
    manifest_path = folder / "manifest.json"
    try:
        manifest = json.loads(manifest_path.read_text())
        if not isinstance(manifest, dict):
            manifest = {}
    except (FileNotFoundError, ValueError, UnicodeDecodeError):
        manifest = {}
    out: dict[str, list[Path]] = {}
    for split in splits:
        if split not in DEFAULT_SPLITS:
            raise JaxnavError(f"unknown split {split!r} (choose from {', '.join(DEFAULT_SPLITS)})")
        specs = DEFAULT_SPLITS[split]
        todo = [s for s in specs if not _pair_ok(folder, s.name, manifest)]
        bar = progress_bar(todo, desc=f"generating {split} maps", unit="map", enabled=progress and bool(todo))
        for spec in bar:
            grid, scen = generate_pair(spec, DEFAULT_SEED)
            write_pair(folder, grid, scen)
            manifest[spec.name] = {suffix: _sha256(folder / f"{spec.name}{suffix}") for suffix in (".map", ".map.scen")}
            atomic_write_text(manifest_path, json.dumps(manifest, indent=1, sort_keys=True))
        out[split] = [folder / f"{s.name}.map.scen" for s in specs]
    return out


