"""Benchmark: the online planners (greedy, Bug2, LRTA*, D* Lite, the replanning-A* twin) on DAO problems,
beside A* (:func:`jaxnav.planning.optimal.astar`, which knows the whole map) on the same problems in the same run.

Problems: ``--problems`` DAO problems with optimal length <= 300, sampled with a fixed seed over every
DAO scenario file; the strict protocol (no corner cutting, the goal cell, budget ``2x`` the A* steps) and
the same with ``--budget-factor`` (default 10). The replanning-A* twin, which runs a whole A* every step,
runs on the first ``--oracle-problems`` of them only (its figures say on how many).

Figures per planner: success rate at both budgets; per path the median wall time of a problem (threads
mode: each problem timed by its thread) and per step the median of (problem time / moves); the total wall
time of the whole batch in the three modes (serial, threads, prange) at the 2x budget, hence the parallel
speed-ups; compile (or cache load) time apart, from a first call on a tiny map; memory per agent on a
512x512 map. A*: median time per path with a reused workspace per map, one thread.

Run: ``python benchmarks/planners.py [--problems N] [--json]``; with ``--json`` the last line is one JSON
object with every figure.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from jaxnav.maps.mapio import load_pair
from jaxnav.planning import optimal as A
from jaxnav.planning.online import (
    MODES,
    map_steps,
    memory_per_agent,
    run_planner,
    run_problems,
)
from jaxnav.sim.rules import Protocol


def default_movingai() -> Path:
    return Path(os.environ.get("JAXNAV_MOVINGAI", REPO.parent / "shared" / "movingai")).resolve()


def load_dao(root: Path, count: int, seed: int, longest: float = 300.0):
    """(grids, map_index i64[N], starts, goals i32[N, 2], optimal f64[N]) of ``count`` sampled DAO problems."""
    rows = []
    grids = []
    for scen_path in sorted((root / "dao").glob("*.map.scen")):
        grid, scen = load_pair(scen_path)
        keep = np.flatnonzero(scen.optimal <= longest)
        if len(keep) == 0:
            continue
        for j in keep:
            rows.append((len(grids), scen.start[j], scen.goal[j], scen.optimal[j]))
        grids.append(grid)
    if not rows:
        raise SystemExit(f"no DAO problems under {root / 'dao'} (set JAXNAV_MOVINGAI)")
    pick = np.sort(np.random.default_rng(seed).choice(len(rows), size=min(count, len(rows)), replace=False))
    sel = [rows[i] for i in pick]
    used = sorted({m for m, *_ in sel})
    remap = {m: i for i, m in enumerate(used)}
    return ([grids[m] for m in used], np.array([remap[m] for m, *_ in sel]), np.array([s for _, s, _, _ in sel]),
            np.array([g for _, _, g, _ in sel]), np.array([o for *_, o in sel]))


def time_astar(grids, map_index, starts, goals):
    """(A* step counts i32[N], per-path seconds f64[N]) with one reused workspace per map."""
    spaces = {}
    steps = np.empty(len(starts), np.int32)
    seconds = np.empty(len(starts))
    for i, (m, s, g) in enumerate(zip(map_index, starts, goals)):
        ws = spaces.setdefault(m, A.make_workspace(grids[m].blocked))
        t0 = time.perf_counter()
        res = A.astar(grids[m].blocked, s, g, workspace=ws)
        seconds[i] = time.perf_counter() - t0
        steps[i] = len(res.actions) if math.isfinite(res.length) else -1
    return steps, seconds


def warm(name: str) -> dict:
    """Compile / cache-load seconds of each mode, from calls on a tiny map."""
    blocked = np.zeros((6, 6), bool)
    out = {}
    for mode in MODES:
        t0 = time.perf_counter()
        run_planner(name, blocked, [(0, 0)], [(5, 5)], [20], mode=mode, trials=1)
        out[mode] = time.perf_counter() - t0
    return out


def per_step(res) -> float:
    moved = res.steps > 0
    return float(np.median(res.seconds[moved] / res.steps[moved])) if moved.any() else float("nan")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=300)
    parser.add_argument("--oracle-problems", type=int, default=40)
    parser.add_argument("--budget-factor", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--planners", default="greedy,bug2,lrta,dstar-lite,replan-astar")
    parser.add_argument("--lrta-trials", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    grids, map_index, starts, goals, optimal = load_dao(default_movingai(), args.problems, args.seed)
    astar_steps, astar_seconds = time_astar(grids, map_index, starts, goals)
    steps_list = map_steps(grids)  # per-map set-up, not timed
    report = {"problems": len(starts), "maps": len(grids), "loadavg_start": open("/proc/loadavg").read().split()[:3],
              "cpus": os.cpu_count(), "workers": args.workers,
              "astar": {"median_path_s": float(np.median(astar_seconds)),
                        "median_step_s": float(np.median(astar_seconds / np.maximum(astar_steps, 1)))},
              "planners": {}}
    strict = Protocol.strict()
    generous = Protocol.strict(name="strict-10x", budget_factor=args.budget_factor)
    print(f"{len(starts)} DAO problems (optimal <= 300) on {len(grids)} maps; A* median "
          f"{report['astar']['median_path_s'] * 1e6:.1f} us/path; load {' '.join(report['loadavg_start'])}")
    header = (f"{'planner':13s} {'n':>4s} {'succ 2x':>7s} {'succ ' + format(args.budget_factor, 'g') + 'x':>8s} "
              f"{'gave up':>7s} {'us/step':>8s} {'ms/path':>8s} {'serial s':>8s} {'threads s':>9s} {'prange s':>8s} "
              f"{'thr x':>5s} {'prg x':>5s} {'MB/agent':>8s} {'compile s':>9s}")
    print(header)
    for name in args.planners.split(","):
        n = len(starts) if name != "replan-astar" else min(args.oracle_problems, len(starts))
        sub = slice(0, n)
        compile_s = warm(name)
        problem = (name, grids, map_index[sub], starts[sub], goals[sub], astar_steps[sub])
        walls = {}
        results = {}
        for mode in ("serial", "threads", "prange"):
            t0 = time.perf_counter()
            results[mode] = run_problems(*problem, strict, mode=mode, workers=args.workers, steps_list=steps_list)
            walls[mode] = time.perf_counter() - t0
        res = results["threads"]
        for mode in ("serial", "prange"):
            assert np.array_equal(results[mode].steps, res.steps), (name, mode)
        t0 = time.perf_counter()
        big = run_problems(*problem, generous, workers=args.workers, steps_list=steps_list)
        wall_big = time.perf_counter() - t0
        solved = res.success
        ratio = res.length[solved] / optimal[sub][solved] if solved.any() else np.array([np.nan])
        fig = {"n": n, "success_2x": float(res.success.mean()), "success_big": float(big.success.mean()),
               "gave_up_2x": float(res.gave_up.mean()), "median_step_s": per_step(res),
               "median_path_s": float(np.median(res.seconds)), "wall_serial_s": walls["serial"],
               "wall_threads_s": walls["threads"], "wall_prange_s": walls["prange"],
               "threads_speedup": walls["serial"] / walls["threads"],
               "prange_speedup": walls["serial"] / walls["prange"],
               "wall_big_threads_s": wall_big, "median_length_ratio_solved_2x": float(np.median(ratio)),
               "mean_length_ratio_solved_2x": float(np.mean(ratio)),
               "astar_median_path_s_same_problems": float(np.median(astar_seconds[sub])),
               "memory_512_bytes": memory_per_agent(name, 512, 512), "compile_s": compile_s}
        report["planners"][name] = fig
        print(f"{name:13s} {n:4d} {fig['success_2x']:7.3f} {fig['success_big']:8.3f} {fig['gave_up_2x']:7.3f} "
              f"{fig['median_step_s'] * 1e6:8.2f} {fig['median_path_s'] * 1e3:8.3f} {walls['serial']:8.2f} "
              f"{walls['threads']:9.2f} {walls['prange']:8.2f} {fig['threads_speedup']:5.2f} "
              f"{fig['prange_speedup']:5.2f} {fig['memory_512_bytes'] / 2**20:8.2f} {sum(compile_s.values()):9.2f}",
              flush=True)
    if args.lrta_trials > 1:  # LRTA*'s promise: repeated trials on the same problems, keeping h
        res = run_problems("lrta", grids, map_index, starts, goals, astar_steps, strict, trials=args.lrta_trials,
                           workers=args.workers, steps_list=steps_list)
        ok = np.isfinite(res.trial_lengths)
        ratios = [float(np.median(res.trial_lengths[ok[:, t], t] / optimal[ok[:, t]])) for t in range(args.lrta_trials)]
        report["lrta_trials"] = {"success": ok.mean(axis=0).tolist(), "median_length_ratio": ratios}
        print("lrta trials (2x budget each): success " + " ".join(f"{v:.3f}" for v in ok.mean(axis=0))
              + "; median length / optimal " + " ".join(f"{v:.3f}" for v in ratios))
    report["loadavg_end"] = open("/proc/loadavg").read().split()[:3]
    print(f"load at the end {' '.join(report['loadavg_end'])}")
    if args.json:
        print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
