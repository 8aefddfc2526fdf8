"""Benchmark: jaxnav's Numba A* against the plain-Python reference and PyPI A* packages.

Solvers, all on the same problems:

- ``ours``        :func:`jaxnav.planning.optimal.astar` with a reused workspace, one call per path
                  (returns the path); ``ours_batch`` is :func:`jaxnav.planning.optimal.solve_many`
                  (lengths only, one compiled loop).
- ``reference``   :func:`jaxnav.testing.paths.astar_python`, plain Python + heapq (same rules).
- ``pathfinding`` the ``pathfinding`` package (pure Python), ``AStarFinder`` with
                  ``DiagonalMovement.only_when_no_obstacle`` (the same no-corner-cutting rule
                  and octile costs); it ignores its ``weight`` argument, so weight 25 is given
                  as a heuristic ``25 * octile``.
- ``pyastar2d``   the ``pyastar2d`` package (C++): different rules -- every move costs the
                  weight of the cell entered (a diagonal costs 1, not sqrt 2) and diagonals
                  may cut corners; no heuristic weight. Its paths are measured in octile
                  length under our rules and reported beside the timings.

Problem sets: ``dao300`` (DAO problems with optimal length <= 300), ``maze512`` (all 512x512
maze problems) and ``paper`` (the first 400 lines of each DAO ``.scen``, optimal length in
[10, 300]: the problems of the paper authors' code), each sampled with a fixed seed; the paper
set is run with weight 1 and weight 25. ``ours`` runs on the whole sample, the slow solvers
on a fixed sub-sample of it, and every ratio compares solvers on that same sub-sample.
Times are medians over ``--repeats`` runs (the slow solvers run once), both wall-clock and
CPU time of this process (``time.process_time``; every solver here is single-threaded, and
CPU time is far less disturbed by other work on a shared machine); per-map set-up
(workspace, pathfinding grid) is not timed. ``ns/node`` divides the CPU time by the nodes
the reference expands on the same problems (ours expands exactly as many).

Run: ``python benchmarks/astar.py [--json] [--quick]``; the last line with ``--json`` is one
JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from jaxnav.maps.mapio import load_pair  # noqa: E402
from jaxnav.moves import STEP_COST, move_index, move_legal  # noqa: E402
from jaxnav.planning import optimal as A  # noqa: E402
from jaxnav.testing.paths import astar_python  # noqa: E402

PAPER_SECONDS = 3.37e-4  # the paper's A* time per Dragon Age path


def default_movingai() -> Path:
    return Path(os.environ.get("JAXNAV_MOVINGAI", REPO.parent / "shared" / "movingai")).resolve()


# ------------------------------------------------------------------------------------------
# Problem sets.


def load_problems(root: Path, folder: str, first_lines: int | None = None, lo: float = 0.0,
                  hi: float = math.inf) -> list[tuple]:
    """All problems (map path, start, goal, optimal) of ``root/folder`` with ``lo <= optimal <= hi``."""
    out = []
    for scen_path in sorted((root / folder).glob("*.map.scen")):
        _, scen = load_pair(scen_path)
        if first_lines is not None:
            scen = scen.take(np.flatnonzero(scen.lines <= first_lines))
        keep = np.flatnonzero((scen.optimal >= lo) & (scen.optimal <= hi))
        for j in keep:
            out.append((scen_path, tuple(scen.start[j]), tuple(scen.goal[j]), float(scen.optimal[j])))
    return out


def sample(problems: list, count: int, seed: int) -> list:
    """``count`` problems drawn without replacement with ``seed``, grouped by map, in file order."""
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(len(problems), size=min(count, len(problems)), replace=False))
    return [problems[i] for i in pick]


def by_map(problems: list) -> dict:
    groups: dict = {}
    for scen_path, s, g, opt in problems:
        groups.setdefault(scen_path, []).append((s, g, opt))
    return groups


# ------------------------------------------------------------------------------------------
# Solvers: each returns (seconds, lengths, extra) for a list of problems on one map.


def octile_length(cells) -> float:
    total = 0.0
    for (r0, c0), (r1, c1) in zip(cells[:-1], cells[1:]):
        total += float(STEP_COST[move_index(int(r1 - r0), int(c1 - c0))])
    return total


def _clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _since(t0: tuple[float, float]) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) since ``t0``."""
    return time.perf_counter() - t0[0], time.process_time() - t0[1]


class Ours:
    name = "ours"

    def setup(self, blocked):
        return A.make_workspace(blocked)

    def run(self, ctx, blocked, problems, weight):
        out = []
        t0 = _clock()
        for s, g, _ in problems:
            out.append(A.astar(blocked, s, g, weight=weight, workspace=ctx).length)
        return _since(t0), out, {}


class OursBatch(Ours):
    name = "ours_batch"

    def run(self, ctx, blocked, problems, weight):
        starts = np.array([p[0] for p in problems], np.int64)
        goals = np.array([p[1] for p in problems], np.int64)
        t0 = _clock()
        lengths, expanded = A.solve_many(blocked, starts, goals, weight=weight, workspace=ctx)
        return _since(t0), lengths.tolist(), {"expanded": int(expanded.sum())}


class Reference:
    name = "reference"

    def setup(self, blocked):
        return None

    def run(self, ctx, blocked, problems, weight):
        out, expanded = [], 0
        t0 = _clock()
        for s, g, _ in problems:
            length, exp, _ = astar_python(blocked, s, g, weight=weight)
            out.append(length)
            expanded += exp
        return _since(t0), out, {"expanded": expanded}


class PathfindingPkg:
    name = "pathfinding"

    def setup(self, blocked):
        from pathfinding.core.grid import Grid

        return Grid(matrix=(~blocked).astype(np.int8).tolist())

    def run(self, grid, blocked, problems, weight):
        from pathfinding.core.diagonal_movement import DiagonalMovement
        from pathfinding.core.heuristic import octile
        from pathfinding.finder.a_star import AStarFinder

        heuristic = (lambda dx, dy: weight * octile(dx, dy)) if weight != 1.0 else octile
        finder = AStarFinder(heuristic=heuristic, diagonal_movement=DiagonalMovement.only_when_no_obstacle)
        out, runs = [], 0
        t0 = _clock()
        for (sr, sc), (gr, gc), _ in problems:
            grid.cleanup()
            path, n = finder.find_path(grid.node(sc, sr), grid.node(gc, gr), grid)
            out.append(octile_length([(node.y, node.x) for node in path]) if path else math.inf)
            runs += n
        return _since(t0), out, {"own_iterations": runs}


class PyAstar2d:
    name = "pyastar2d"

    def setup(self, blocked):
        return np.where(blocked, np.inf, 1.0).astype(np.float32)

    def run(self, weights, blocked, problems, weight):
        import pyastar2d

        paths = []
        t0 = _clock()
        for s, g, _ in problems:
            paths.append(pyastar2d.astar_path(weights, s, g, allow_diagonal=True))
        seconds = _since(t0)
        out, cutting = [], 0
        for path in paths:
            if path is None:
                out.append(math.inf)
                continue
            out.append(octile_length(path))
            legal = all(move_legal(blocked, int(a[0]), int(a[1]), move_index(int(b[0] - a[0]), int(b[1] - a[1])))
                        for a, b in zip(path[:-1], path[1:]))
            cutting += not legal
        return seconds, out, {"paths_cutting_corners": cutting}


def time_solver(solver, problems: list, weight: float, repeats: int, blocked_cache: dict) -> dict:
    """Median wall and CPU seconds over ``repeats`` and the lengths of ``solver`` on ``problems``."""
    groups = by_map(problems)
    walls, cpus, lengths, extra = [], [], None, {}
    for _ in range(repeats):
        wall = cpu = 0.0
        lens, ext = [], {}
        for scen_path, probs in groups.items():
            blocked = blocked_cache[scen_path]
            ctx = solver.setup(blocked)
            (w, c), out, e = solver.run(ctx, blocked, probs, weight)
            wall += w
            cpu += c
            lens.extend(out)
            for k, v in e.items():
                ext[k] = ext.get(k, 0) + v
        walls.append(wall)
        cpus.append(cpu)
        lengths, extra = lens, ext
    optimal = np.array([p[3] for p in problems])
    lens = np.array(lengths, float)
    err = lens - optimal
    tol = 1e-5 * np.maximum(1.0, optimal)
    return {
        "solver": solver.name,
        "problems": len(problems),
        "wall_seconds_median": statistics.median(walls),
        "cpu_seconds_median": statistics.median(cpus),
        "wall_seconds_all": walls,
        "cpu_seconds_all": cpus,
        "cpu_seconds_per_path": statistics.median(cpus) / len(problems),
        "wall_seconds_per_path": statistics.median(walls) / len(problems),
        "longer_than_optimal": int((err > tol).sum()),
        "shorter_than_optimal": int((err < -tol).sum()),
        "unsolved": int((~np.isfinite(lens)).sum()),
        "mean_excess": float(np.mean(np.where(np.isfinite(err), err, 0.0))),
        **extra,
    }


# ------------------------------------------------------------------------------------------
# Compile time of the Numba kernels, in fresh processes.

_COMPILE_SNIPPET = """
import time
w0, c0 = time.perf_counter(), time.process_time()
import numpy as np
import jaxnav.planning.optimal as A
w1, c1 = time.perf_counter(), time.process_time()
b = np.zeros((4, 4), bool)
A.astar(b, (0, 0), (3, 3)); A.solve_many(b, np.zeros((1, 2), np.int64), np.ones((1, 2), np.int64))
f = A.distance_field(b, (3, 3)); A.field_path(b, f, (0, 0), (3, 3)); A.field_actions(b, f, (3, 3))
w2, c2 = time.perf_counter(), time.process_time()
print(w1 - w0, c1 - c0, w2 - w1, c2 - c1)
"""


def compile_times() -> dict:
    """Wall and CPU seconds to import and to make the first call of every kernel, in fresh
    processes: with an empty Numba cache (compiling), then with the cache just written."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(REPO))
        out = {}
        for label in ("cold", "cached"):
            res = subprocess.run([sys.executable, "-c", _COMPILE_SNIPPET], env=env, capture_output=True,
                                 text=True, check=True)
            vals = [float(v) for v in res.stdout.split()]
            for key, v in zip(("import_wall_s", "import_cpu_s", "first_calls_wall_s", "first_calls_cpu_s"), vals):
                out[f"{label}_{key}"] = v
    return out


# ------------------------------------------------------------------------------------------


def machine() -> dict:
    import numba

    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines()
        model = next((ln.split(":", 1)[1].strip() for ln in lscpu if ln.startswith("Model name")), "?")
    except OSError:
        model = "?"
    return {"cpu": model, "cores": os.cpu_count(), "python": platform.python_version(),
            "numba": numba.__version__, "numpy": np.__version__, "load_avg_1m_at_start": os.getloadavg()[0]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--movingai", type=Path, default=default_movingai())
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sample", type=int, default=3000,
                        help="problems per set for ours (maze512: a tenth of it)")
    parser.add_argument("--slow-sample", type=int, default=150,
                        help="problems per set for every solver, the slow ones included (maze512: a seventh)")
    parser.add_argument("--quick", action="store_true", help="tiny samples, one repeat (smoke test)")
    parser.add_argument("--compile-only", action="store_true", help="only measure the Numba compile time")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.quick:
        args.sample, args.slow_sample, args.repeats = 60, 9, 1

    info = {"machine": machine(), "compile": compile_times(), "seed": args.seed, "repeats": args.repeats}
    print(f"machine: {info['machine']}")
    print(f"numba compile: {info['compile']}")
    if args.compile_only:
        if args.json:
            print(json.dumps(info))
        return 0
    warm = np.zeros((2, 2), bool)  # load the compiled kernels before any timing
    for w in (1.0, 25.0):
        A.astar(warm, (0, 0), (1, 1), weight=w)
        A.solve_many(warm, np.zeros((1, 2), np.int64), np.ones((1, 2), np.int64), weight=w)

    root = args.movingai
    # (name, weight, loader, problems for ours, problems for every solver); maze problems are
    # about 50x longer to solve, so their samples are smaller.
    sets = [
        ("dao300", 1.0, lambda: load_problems(root, "dao", hi=300.0), args.sample, args.slow_sample),
        ("maze512", 1.0, lambda: load_problems(root, "maze"), max(3, args.sample // 10),
         max(3, args.slow_sample // 7)),
        ("paper", 1.0, lambda: load_problems(root, "dao", first_lines=400, lo=10.0, hi=300.0),
         args.sample, args.slow_sample),
        ("paper", 25.0, None, args.sample, args.slow_sample),
    ]
    results = []
    cache: dict = {}
    blocked_cache: dict = {}
    for name, weight, loader, count, slow_count in sets:
        if loader is not None:
            cache[name] = loader()
        everything = cache[name]
        big = sample(everything, count, args.seed)
        small = sample(big, slow_count, args.seed + 1)
        for scen_path in by_map(big):
            if scen_path not in blocked_cache:
                blocked_cache[scen_path] = load_pair(scen_path)[0].blocked
        label = f"{name} w={weight:g}"
        print(f"\n== {label}: {len(everything)} problems in the set, ours on {len(big)}, all solvers on {len(small)}")
        row = {"set": name, "weight": weight, "set_size": len(everything), "big_sample": len(big),
               "small_sample": len(small)}
        row["ours_big"] = time_solver(Ours(), big, weight, args.repeats, blocked_cache)
        row["ours_batch_big"] = time_solver(OursBatch(), big, weight, args.repeats, blocked_cache)
        small_rows = {}
        solvers = [Ours(), OursBatch(), Reference(), PathfindingPkg()] + ([PyAstar2d()] if weight == 1.0 else [])
        for solver in solvers:
            reps = args.repeats if solver.name.startswith("ours") else 1
            small_rows[solver.name] = time_solver(solver, small, weight, reps, blocked_cache)
        expanded = small_rows["reference"]["expanded"]
        ref = small_rows["reference"]
        for r in small_rows.values():
            r["cpu_ns_per_node"] = 1e9 * r["cpu_seconds_median"] / expanded
            r["cpu_speedup_vs_reference"] = ref["cpu_seconds_median"] / r["cpu_seconds_median"]
            r["wall_speedup_vs_reference"] = ref["wall_seconds_median"] / r["wall_seconds_median"]
        row["small"] = small_rows
        row["same_expanded_as_reference"] = small_rows["ours_batch"]["expanded"] == expanded
        row["reference_mean_expanded"] = expanded / len(small)
        results.append(row)
        b, bb = row["ours_big"], row["ours_batch_big"]
        print(f"ours on {len(big)}: {b['cpu_seconds_per_path']:.3g} CPU s/path "
              f"({b['wall_seconds_per_path']:.3g} wall) with astar(), {bb['cpu_seconds_per_path']:.3g} CPU s/path "
              f"({bb['wall_seconds_per_path']:.3g} wall) with solve_many(); longer than listed "
              f"{b['longer_than_optimal']}, shorter {b['shorter_than_optimal']}")
        print(f"{'solver':<12} {'CPU s/path':>10} {'wall s/path':>11} {'CPU ns/node':>11} {'x ref CPU':>9} "
              f"{'x ref wall':>10} {'longer':>6} {'shorter':>7}  notes")
        for r in small_rows.values():
            notes = {k: r[k] for k in ("own_iterations", "paths_cutting_corners") if k in r}
            if r["longer_than_optimal"]:
                notes["mean_excess"] = round(r["mean_excess"], 3)
            print(f"{r['solver']:<12} {r['cpu_seconds_per_path']:>10.3g} {r['wall_seconds_per_path']:>11.3g} "
                  f"{r['cpu_ns_per_node']:>11.1f} {r['cpu_speedup_vs_reference']:>9.1f} "
                  f"{r['wall_speedup_vs_reference']:>10.1f} {r['longer_than_optimal']:>6} "
                  f"{r['shorter_than_optimal']:>7}  {notes}")
        print(f"(reference expands {expanded / len(small):.1f} nodes per path on this sub-sample; "
              f"ours the same count: {row['same_expanded_as_reference']})")

    paper = [r for r in results if r["set"] == "paper"]
    summary = {}
    for r in paper:
        summary[f"paper_w{r['weight']:g}_ours_cpu_s_per_path"] = r["ours_big"]["cpu_seconds_per_path"]
        summary[f"paper_w{r['weight']:g}_ours_wall_s_per_path"] = r["ours_big"]["wall_seconds_per_path"]
    summary["paper_seconds"] = PAPER_SECONDS
    summary["min_cpu_speedup_vs_reference"] = min(r["small"]["ours"]["cpu_speedup_vs_reference"] for r in results)
    summary["min_wall_speedup_vs_reference"] = min(r["small"]["ours"]["wall_speedup_vs_reference"] for r in results)
    info["machine"]["load_avg_1m_at_end"] = os.getloadavg()[0]
    print(f"\nsummary: {summary}")
    if args.json:
        print(json.dumps({**info, "results": results, "summary": summary}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
