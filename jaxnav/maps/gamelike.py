"""Seeded generators of game-like maps in the character of the Dragon Age: Origins benchmark maps.

The Dragon Age maps (``../shared/movingai/dao``) are open areas, rooms joined by passages
and caves with irregular walls, set in a mass of blocked cells; the benchmark's mazes and
random maps (:mod:`jaxnav.maps.generators`) have none of that. Three kinds, each a function
``(height, width, param, rng) -> bool[H, W]`` (True = blocked) like
:func:`jaxnav.maps.generators.maze_grid`, registered in :data:`GENERATORS`:

- **rooms** (``param`` = the usual widest door, cells): the map is cut recursively in two
  (a BSP tree, leaves at least :data:`ROOM_MIN_LEAF` cells a side); most leaves hold a
  rectangular room (some L-shaped, some with pillars), some stay solid; the two halves of
  every cut are joined by an L-shaped corridor 1..``param`` cells wide between a random room
  of each half, and one join in four is a wide opening (2..4 x ``param``).
- **caves** (``param`` = the initial fill %, 40..55 sensible): cells blocked at random with
  probability ``param``/100 on a grid at half resolution (the border blocked), then
  :data:`CAVE_ITERATIONS` rounds of the 4-5 rule (a cell is a wall when at least 5 of the
  9 cells of its 3x3 block are walls), scaled up 2x and smoothed once more at full size.
- **open** (``param`` = obstacle density %): an open field with discs, ellipses and
  rectangles of log-uniform sizes (1 to 1/6 of the map side) dropped in until at least
  ``param`` % of the cells are covered; half of them cluster around a few random centres,
  so the density varies over the map. The covered fraction ends in
  ``[param / 100, param / 100 + OPEN_MAX_SIDE_FRAC ** 2]``.

Every kind ends with :func:`jaxnav.maps.regions.fill_unreachable`: free cells outside the
largest region reachable under the move rule (8 moves, no corner cutting, hence
4-connectivity) are blocked, so every pair of free cells is solvable. Each generator draws
only from the ``numpy.random.Generator`` it is given.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from jaxnav.errors import JaxnavError
from jaxnav.maps.regions import fill_unreachable

ROOM_MIN_LEAF = 14  # smallest side of a BSP leaf (cells)
ROOM_SOLID_P = 0.2  # chance that a leaf holds no room
ROOM_WIDE_P = 0.25  # chance that a join is a wide opening (2..4 x the door width)
CAVE_ITERATIONS = 5  # rounds of the 4-5 rule
CAVE_SCALE = 2  # caves are grown at 1/CAVE_SCALE resolution, so passages are wider
OPEN_MAX_SIDE_FRAC = 1 / 6  # largest obstacle side, as a fraction of the shorter map side
DEFAULT_PARAMS = {"rooms": 4, "caves": 45, "open": 20}


def _check_size(kind: str, height: int, width: int, least: int) -> None:
    if min(height, width) < least:
        raise JaxnavError(f"a {height}x{width} {kind} map is too small (each side must be >= {least})")


def _percent(kind: str, value: int, low: int = 0, high: int = 99) -> None:
    if not low <= value <= high:
        raise JaxnavError(f"{kind} percentage must be in {low}..{high}, got {value}")


# ---------------------------------------------------------------------------- rooms


def bsp_leaves(height: int, width: int, rng: np.random.Generator,
               min_leaf: int = ROOM_MIN_LEAF) -> tuple[list[tuple[int, int, int, int]], list[tuple[int, int, int]]]:
    """A BSP cut of the ``[1, H-1) x [1, W-1)`` interior: ``(leaves, cuts)``.

    ``leaves``: ``(r0, c0, r1, c1)`` half-open rectangles; ``cuts``: ``(node, left, right)``
    indices into a node list where leaves are nodes ``0..len(leaves)-1`` in order, listed
    children before parents, so joining along ``cuts`` in order connects everything.
    """
    leaves: list[tuple[int, int, int, int]] = []
    cuts: list[tuple[int, int, int]] = []
    pending: list[tuple[tuple[str, int], tuple[str, int]]] = []  # inner nodes; numbered after all leaves

    def grow(r0: int, c0: int, r1: int, c1: int) -> tuple[str, int]:
        h, w = r1 - r0, c1 - c0
        can_r, can_c = h >= 2 * min_leaf, w >= 2 * min_leaf
        if not (can_r or can_c) or (min(h, w) < 3 * min_leaf and rng.random() < 0.15):
            leaves.append((r0, c0, r1, c1))
            return ("leaf", len(leaves) - 1)
        along_rows = can_r and (not can_c or (h > w if abs(h - w) > min_leaf else rng.random() < 0.5))
        if along_rows:
            cut = int(rng.integers(r0 + min_leaf, r1 - min_leaf + 1))
            a, b = grow(r0, c0, cut, c1), grow(cut, c0, r1, c1)
        else:
            cut = int(rng.integers(c0 + min_leaf, c1 - min_leaf + 1))
            a, b = grow(r0, c0, r1, cut), grow(r0, cut, r1, c1)
        pending.append((a, b))
        return ("node", len(pending) - 1)

    grow(1, 1, height - 1, width - 1)
    n = len(leaves)

    def node_id(ref: tuple[str, int]) -> int:
        return ref[1] if ref[0] == "leaf" else n + ref[1]

    for i, (a, b) in enumerate(pending):
        cuts.append((n + i, node_id(a), node_id(b)))
    return leaves, cuts


def _room_in(leaf: tuple[int, int, int, int], rng: np.random.Generator) -> list[tuple[int, int, int, int]]:
    """One room (1 or 2 overlapping rectangles) inside a leaf, with a margin of wall around it."""
    r0, c0, r1, c1 = leaf
    h, w = r1 - r0, c1 - c0
    top, left = int(rng.integers(1, max(2, h // 3))), int(rng.integers(1, max(2, w // 3)))
    bottom, right = int(rng.integers(1, max(2, h // 3))), int(rng.integers(1, max(2, w // 3)))
    rect = (r0 + top, c0 + left, max(r0 + top + 3, r1 - bottom), max(c0 + left + 3, c1 - right))
    rects = [rect]
    if rng.random() < 0.3:  # an L-shaped room: a second rectangle sharing a corner region
        ra, ca, rb, cb = rect
        rh, rw = rb - ra, cb - ca
        sub_h, sub_w = int(rng.integers(max(1, rh // 3), rh + 1)), int(rng.integers(max(1, rw // 3), rw + 1))
        rr = int(rng.integers(r0 + 1, max(r0 + 2, r1 - sub_h)))
        cc = int(rng.integers(c0 + 1, max(c0 + 2, c1 - sub_w)))
        rects.append((rr, cc, min(rr + sub_h, r1 - 1), min(cc + sub_w, c1 - 1)))
    return rects


def _carve_corridor(free: np.ndarray, a: tuple[int, int], b: tuple[int, int], width: int, rows_first: bool) -> None:
    """Open an L-shaped corridor ``width`` cells wide from cell ``a`` to cell ``b`` (inside the border)."""
    height, w_map = free.shape
    (ra, ca), (rb, cb) = a, b
    corner = (rb, ca) if rows_first else (ra, cb)
    for (p, q) in ((a, corner), (corner, b)):
        r_lo, r_hi = min(p[0], q[0]), max(p[0], q[0])
        c_lo, c_hi = min(p[1], q[1]), max(p[1], q[1])
        half = (width - 1) // 2
        r_lo, r_hi = r_lo - half, r_hi - half + width - 1
        c_lo, c_hi = c_lo - half, c_hi - half + width - 1
        free[max(1, r_lo):min(height - 1, r_hi + 1), max(1, c_lo):min(w_map - 1, c_hi + 1)] = True


def rooms_grid(height: int, width: int, door: int, rng: np.random.Generator) -> np.ndarray:
    """bool[H, W]: rooms of varied size in a BSP layout joined by corridors and doors up to ``door`` wide."""
    if door < 1:
        raise JaxnavError(f"rooms door width must be >= 1, got {door}")
    _check_size("rooms", height, width, 2 * ROOM_MIN_LEAF + 2)

    leaves, cuts = bsp_leaves(height, width, rng)
    free = np.zeros((height, width), dtype=bool)
    rooms: list[list[tuple[int, int, int, int]] | None] = []
    for leaf in leaves:
        if rng.random() < ROOM_SOLID_P:
            rooms.append(None)
            continue
        rects = _room_in(leaf, rng)
        for r0, c0, r1, c1 in rects:
            free[r0:r1, c0:c1] = True
        ra, ca, rb, cb = rects[0]
        if (rb - ra) * (cb - ca) >= 200 and rng.random() < 0.5:  # pillars in big rooms
            for _ in range(int(rng.integers(1, 6))):
                ph, pw = int(rng.integers(1, 4)), int(rng.integers(1, 4))
                pr = int(rng.integers(ra + 2, max(ra + 3, rb - 2 - ph)))
                pc = int(rng.integers(ca + 2, max(ca + 3, cb - 2 - pw)))
                free[pr:pr + ph, pc:pc + pw] = False
        rooms.append(rects)
    members: list[list[int]] = [[i] if rooms[i] is not None else [] for i in range(len(leaves))]
    members += [[] for _ in cuts]
    for node, left, right in cuts:
        if members[left] and members[right]:
            cells = []
            for side in (left, right):
                rects = rooms[members[side][int(rng.integers(len(members[side])))]]
                r0, c0, r1, c1 = rects[0]
                cells.append((int(rng.integers(r0, r1)), int(rng.integers(c0, c1))))
            if rng.random() < ROOM_WIDE_P:
                w = door * int(rng.integers(2, 5))
            else:
                w = int(rng.integers(1, door + 1))
            _carve_corridor(free, cells[0], cells[1], w, bool(rng.random() < 0.5))
        members[node] = members[left] + members[right]
    return fill_unreachable(~free)


# ---------------------------------------------------------------------------- caves


def wall_counts(wall: np.ndarray) -> np.ndarray:
    """i32[H, W]: walls in each cell's 3x3 block (itself included; outside the map counts as wall)."""
    padded = np.pad(wall, 1, constant_values=True).astype(np.int32)
    h, w = wall.shape
    return sum(padded[dr:dr + h, dc:dc + w] for dr in range(3) for dc in range(3))


def smooth_caves(wall: np.ndarray, iterations: int) -> np.ndarray:
    """bool[H, W]: ``iterations`` rounds of the 4-5 rule (wall where >= 5 of the 3x3 block are walls)."""
    for _ in range(iterations):
        wall = wall_counts(wall) >= 5
    return wall


def caves_grid(height: int, width: int, fill_percent: int, rng: np.random.Generator) -> np.ndarray:
    """bool[H, W]: cellular-automaton caves from a ``fill_percent`` % random fill at half resolution."""
    _percent("caves fill", fill_percent, 1, 99)
    _check_size("caves", height, width, 8)

    h, w = -(-height // CAVE_SCALE), -(-width // CAVE_SCALE)
    wall = rng.random((h, w)) < fill_percent / 100
    wall[0, :] = wall[-1, :] = wall[:, 0] = wall[:, -1] = True
    wall = smooth_caves(wall, CAVE_ITERATIONS)
    wall = np.repeat(np.repeat(wall, CAVE_SCALE, axis=0), CAVE_SCALE, axis=1)[:height, :width]
    wall = smooth_caves(wall, 1)
    return fill_unreachable(wall)


# ---------------------------------------------------------------------------- open areas


def _stamp(blocked: np.ndarray, centre: tuple[int, int], half_h: int, half_w: int, round_: bool) -> int:
    """Block a rectangle or an ellipse around ``centre``; returns how many cells became blocked."""
    height, width = blocked.shape
    r0, r1 = max(0, centre[0] - half_h), min(height, centre[0] + half_h + 1)
    c0, c1 = max(0, centre[1] - half_w), min(width, centre[1] + half_w + 1)
    if r0 >= r1 or c0 >= c1:
        return 0
    window = blocked[r0:r1, c0:c1]
    if round_:
        rr = (np.arange(r0, r1) - centre[0])[:, None] / (half_h + 0.5)
        cc = (np.arange(c0, c1) - centre[1])[None, :] / (half_w + 0.5)
        shape = rr ** 2 + cc ** 2 <= 1.0
    else:
        shape = np.ones(window.shape, dtype=bool)
    new = int(np.count_nonzero(shape & ~window))
    window |= shape
    return new


def scatter_obstacles(height: int, width: int, density_percent: int, rng: np.random.Generator) -> np.ndarray:
    """bool[H, W]: discs, ellipses and rectangles until at least ``density_percent`` % of cells are covered."""
    _percent("open density", density_percent, 0, 60)
    blocked = np.zeros((height, width), dtype=bool)
    target = height * width * density_percent // 100
    max_half = max(1, int(min(height, width) * OPEN_MAX_SIDE_FRAC) // 2)
    clusters = rng.integers(0, [height, width], size=(int(rng.integers(2, 6)), 2))
    spread = min(height, width) / 8
    covered = 0
    while covered < target:
        if rng.random() < 0.5:
            centre = rng.integers(0, [height, width])
        else:
            c = clusters[int(rng.integers(len(clusters)))]
            centre = np.clip(np.round(c + rng.normal(0, spread, 2)).astype(np.int64), 0, [height - 1, width - 1])
        half = np.exp(rng.uniform(0, np.log(max_half + 1), 2)).astype(np.int64) - 1  # log-uniform 0..max_half
        round_ = bool(rng.random() < 0.5)
        covered += _stamp(blocked, (int(centre[0]), int(centre[1])), int(half[0]), int(half[1]), round_)
    return blocked


def open_grid(height: int, width: int, density_percent: int, rng: np.random.Generator) -> np.ndarray:
    """bool[H, W]: an open area with obstacles of varied size covering ``density_percent`` % (clustered)."""
    _check_size("open", height, width, 2)

    return fill_unreachable(scatter_obstacles(height, width, density_percent, rng))


# ---------------------------------------------------------------------------- registry

GENERATORS: dict[str, Callable[[int, int, int, np.random.Generator], np.ndarray]] = {
    "rooms": rooms_grid,
    "caves": caves_grid,
    "open": open_grid,
}
