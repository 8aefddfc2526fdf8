"""``python -m jaxnav.astar SCEN [SCEN ...]``: re-solve Moving AI scenario files with A* and compare them
with their listed optimal lengths (the library: :mod:`jaxnav.planning.optimal`)."""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import multiprocessing
import sys
import time
from pathlib import Path

import numpy as np

from jaxnav.cli import ArgumentParser, positive_int
from jaxnav.errors import JaxnavError, cli_main
from jaxnav.maps.mapio import load_pair, map_path_for_scen
from jaxnav.planning.optimal import TOLERANCE_RULE, check_scenarios, check_weight, solve_many
from jaxnav.progress import progress_bar


def _check_file(path: Path, weight: float, max_problems: int | None) -> dict:
    """One file's report (see :func:`check_scenarios`), or ``{"error": message}`` for bad input."""
    try:
        grid, scen = load_pair(path)
    except JaxnavError as err:  # returned, not raised: it has to cross a process boundary
        return {"error": str(err)}
    return check_scenarios(grid, scen, weight, max_problems)


def _weight(text: str) -> float:
    try:
        return check_weight(float(text))
    except ValueError:  # InputError is a ValueError too
        raise argparse.ArgumentTypeError(f"must be a finite number >= 1, got {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m jaxnav.astar`` argument parser."""
    parser = ArgumentParser(
        prog="python -m jaxnav.astar",
        description="Re-solve Moving AI scenario files with jaxnav's A* (the map is found beside "
                    "each NAME.map.scen) and compare with the listed optimal lengths, to the digits each line "
                    "lists (version 1 and 1.0 files); a problem on water is solved on the water. "
                    "Exit status 1 on any mismatch, 2 on bad input.",
    )
    parser.add_argument("scen", nargs="+", type=Path, help="scenario files (NAME.map.scen)")
    parser.add_argument("--max-problems", type=positive_int, default=None, metavar="N",
                        help="solve N problems spread evenly over each file (default: all)")
    parser.add_argument("--weight", type=_weight, default=1.0, metavar="W",
                        help="heuristic weight (default 1 = optimal; with W > 1 only paths "
                             "shorter than listed count as mismatches)")
    parser.add_argument("--jobs", type=positive_int, default=1, metavar="J",
                        help="solve J files at a time in separate processes (default 1)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object with the totals and per-file results as the last line")
    return parser


def _summary_line(label: str, rep: dict) -> str:
    text = (f"{label}: {rep['problems']} problems, {rep['mismatches']} mismatches, "
            f"max |error| {rep['max_abs_error']:.3g}, {rep['mean_seconds_per_path']:.3g} s/path, "
            f"{rep['mean_expanded']:.1f} expanded/path")
    if rep.get("suboptimal"):
        text += f", {rep['suboptimal']} suboptimal"
    if rep.get("unreachable"):
        text += f", {rep['unreachable']} unreachable"
    if rep.get("on_water"):
        text += f", {rep['on_water']} on water"
    return text


@cli_main
def main(argv: list[str] | None = None) -> int:
    """``python -m jaxnav.astar SCEN [SCEN ...] [--max-problems N] [--json] [--weight W] [--jobs J]``."""
    args = build_parser().parse_args(argv)
    for path in args.scen:
        if not path.is_file():
            raise JaxnavError(f"{path}: {'is a folder, not a file' if path.is_dir() else 'file not found'}")
        map_path_for_scen(path)  # a bad file name fails here, before any work
    wall0 = time.perf_counter()
    t0 = time.perf_counter()
    solve_many(np.zeros((2, 2), bool), np.zeros((1, 2), np.int64), np.ones((1, 2), np.int64), args.weight)
    compile_seconds = time.perf_counter() - t0

    jobs = min(args.jobs, len(args.scen))
    pool = None
    if jobs > 1:  # spawned, not forked: the caller may hold threads (JAX, a test runner)
        pool = concurrent.futures.ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"))
    try:
        if pool is None:
            results = (_check_file(p, args.weight, args.max_problems) for p in args.scen)
        else:
            import jaxnav.astar as importable  # not __main__, so workers can unpickle the function

            n = len(args.scen)
            results = pool.map(importable._check_file, args.scen, [args.weight] * n, [args.max_problems] * n)
        reports = []
        with progress_bar(total=len(args.scen), unit="file", dynamic_ncols=True, mininterval=0.5) as bar:
            for path, rep in zip(args.scen, results):
                if "error" in rep:
                    raise JaxnavError(rep["error"])
                reports.append(rep)
                bar.update(1)
                bar.set_postfix_str(path.name)
                bar.write(_summary_line(str(path), rep), file=sys.stdout)
                for mis in rep["first_mismatches"]:
                    bar.write(f"  mismatch at {path}:{mis['line']}: ours {mis['ours']:.8f}, "
                               f"listed {mis['listed']:.8f}", file=sys.stdout)
    finally:
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)

    problems = sum(r["problems"] for r in reports)
    seconds = sum(r["seconds"] for r in reports)
    total = {
        "files": len(reports),
        "problems": problems,
        "on_water": sum(r["on_water"] for r in reports),
        "mismatches": sum(r["mismatches"] for r in reports),
        "unreachable": sum(r["unreachable"] for r in reports),
        "suboptimal": sum(r["suboptimal"] for r in reports),
        "max_abs_error": max(r["max_abs_error"] for r in reports),
        "mean_seconds_per_path": seconds / problems,
        "mean_expanded": sum(r["mean_expanded"] * r["problems"] for r in reports) / problems,
        "solve_seconds": seconds,
        "solve_cpu_seconds": sum(r["cpu_seconds"] for r in reports),
        "jobs": jobs,
        "compile_seconds": compile_seconds,
        "wall_seconds": time.perf_counter() - wall0,
        "weight": args.weight,
        "tolerance": TOLERANCE_RULE,
    }
    print(_summary_line(f"total ({len(reports)} files)", total))
    if args.json:
        total["per_file"] = [{k: v for k, v in r.items() if k != "first_mismatches"} for r in reports]
        print(json.dumps(total))
    return 1 if total["mismatches"] else 0


if __name__ == "__main__":
    sys.exit(main())
