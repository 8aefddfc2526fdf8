"""Data pipeline figures: generator speed, generated-vs-real map statistics, cold and warm
dataset builds. Prints Markdown tables (the source of ``benchmarks/README.md``).

    python benchmarks/data.py [--movingai DIR] [--skip-build]

The cold build uses a fresh temporary cache (map generation included); the warm build is
a second ``python -m jaxnav.dataset`` process on that cache, timed from outside.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from jaxnav.maps.generators import (
    MapSpec,
    generate_grid,
    generate_pair,
    maze_lattice_shape,
    random_obstacles,
)
from jaxnav.maps.mapio import read_map

REPO = Path(__file__).resolve().parents[1]


def maze_stats(blocked: np.ndarray, corridor: int) -> dict:
    """Free share, box-graph loops and components, degree shares of a lattice maze."""
    pitch = corridor + 1
    height, width = blocked.shape
    rows, cols = maze_lattice_shape(height, width, corridor)
    r0 = np.arange(rows) * pitch + 1
    c0 = np.arange(cols) * pitch + 1
    east = np.zeros((rows, cols - 1), bool)
    south = np.zeros((rows - 1, cols), bool)
    for j in range(cols - 1):
        east[:, j] = ~blocked[r0, (j + 1) * pitch]
    for i in range(rows - 1):
        south[i, :] = ~blocked[(i + 1) * pitch, c0]
    degree = np.zeros((rows, cols), int)
    degree[:, :-1] += east
    degree[:, 1:] += east
    degree[:-1] += south
    degree[1:] += south
    from scipy import ndimage

    _, comps = ndimage.label(~blocked)
    edges = int(east.sum() + south.sum())
    return {
        "free": float(1 - blocked.mean()),
        "loops": edges - rows * cols + comps,
        "components": comps,
        "dead_end": float((degree == 1).mean()),
        "deg3+": float((degree >= 3).mean()),
        "east_open": float(east.mean()),
    }


def random_stats(blocked: np.ndarray, obstacles: int) -> dict:
    from scipy import ndimage

    _, comps = ndimage.label(~blocked)
    return {"obstacles": obstacles / blocked.size, "free_region": float(1 - blocked.mean()), "components": comps,
            "border_blocked": float(np.concatenate([blocked[0], blocked[-1], blocked[:, 0], blocked[:, -1]]).mean())}


def timed(fn, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench_generators() -> None:
    print("## Generator speed (512x512, best of 3)\n")
    print("| map | grid s | grid + .scen s | problems | full buckets (of 100) | distinct goals |")
    print("|---|---|---|---|---|---|")
    generate_pair(MapSpec("maze", 8, 0, 64), 0)  # compile the distance-field kernel first
    for spec in (MapSpec("maze", 2, 0), MapSpec("maze", 4, 0), MapSpec("maze", 8, 0),
                 MapSpec("random", 25, 0), MapSpec("random", 40, 0)):
        t_grid, _ = timed(lambda spec=spec: generate_grid(spec, 2012))
        t_pair, (grid, scen) = timed(lambda spec=spec: generate_pair(spec, 2012), repeat=1)
        full = int((np.bincount(scen.bucket, minlength=100) >= 10).sum())
        goals = len({tuple(g) for g in scen.goal.tolist()})
        print(f"| {spec.name} | {t_grid:.3f} | {t_pair:.2f} | {len(scen)} | {full} | {goals} |")
    print()


def bench_stats(movingai: Path | None) -> None:
    print("## Generated vs real maps\n")
    print("Mazes (box graph: boxes are the W x W rooms, edges the opened wall segments):\n")
    print("| map | free | loops | components | dead-end boxes | boxes of degree >= 3 | east walls open |")
    print("|---|---|---|---|---|---|---|")
    for corridor in (2, 4, 8):
        rows = []
        if movingai is not None:
            for path in sorted((movingai / "maze").glob(f"maze512-{corridor}-*.map"))[:3]:
                rows.append((f"real {path.stem}", maze_stats(read_map(path).blocked, corridor)))
        for i in range(3):
            spec = MapSpec("maze", corridor, i)
            rows.append((f"ours {spec.name}", maze_stats(generate_grid(spec, 2012).blocked, corridor)))
        for name, s in rows:
            print(f"| {name} | {s['free']:.5f} | {s['loops']} | {s['components']} | {s['dead_end']:.3f} | "
                  f"{s['deg3+']:.3f} | {s['east_open']:.3f} |")
    print("\nRandom maps (obstacles = cells marked @; free region = what is left after filling "
          "the cut-off pockets, marked T in the real files):\n")
    print("| map | obstacles | free region | free components | border blocked |")
    print("|---|---|---|---|---|")
    for percent in (25, 40):
        rows = []
        if movingai is not None:
            for path in sorted((movingai / "random").glob(f"random512-{percent}-*.map"))[:4]:
                text = path.read_text().split("\n", 4)[4]
                rows.append((f"real {path.stem}", random_stats(read_map(path).blocked, text.count("@"))))
        for i in range(4):
            spec = MapSpec("random", percent, i)
            obstacles = random_obstacles(512, 512, percent, spec.rng(2012))
            rows.append((f"ours {spec.name}", random_stats(generate_grid(spec, 2012).blocked, int(obstacles.sum()))))
        for name, s in rows:
            print(f"| {name} | {s['obstacles']:.4f} | {s['free_region']:.4f} | {s['components']} | "
                  f"{s['border_blocked']:.3f} |")
    print()


def bench_build() -> None:
    print("## Dataset build (Table I sizes, default generated maps)\n")
    print("| label source | cold build s (maps generated + paths + obs) | warm `python -m jaxnav.dataset` s (whole process) |")
    print("|---|---|---|")
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        for label in ("field", "astar"):
            cmd = [sys.executable, "-m", "jaxnav.dataset", "--cache-dir", tmp, "--label-source", label, "--no-progress"]
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=REPO)
            cold = time.perf_counter() - t0
            t0 = time.perf_counter()
            out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env, cwd=REPO)
            warm = time.perf_counter() - t0
            assert out.stdout.count("cache hit") == 2, out.stdout
            print(f"| {label} | {cold:.1f} | {warm:.2f} |")
    print("\n(the first row's cold time includes generating the 8 maps; the second reuses them)\n")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--movingai", type=Path, default=Path(os.environ.get("JAXNAV_MOVINGAI", REPO.parent / "shared" / "movingai")))
    p.add_argument("--skip-build", action="store_true")
    args = p.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"Python {platform.python_version()}, numpy {np.__version__}\n")
    movingai = args.movingai if (args.movingai / "maze").is_dir() else None
    bench_generators()
    bench_stats(movingai)
    if not args.skip_build:
        bench_build()


if __name__ == "__main__":
    main()
