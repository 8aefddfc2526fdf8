"""The robot task's halves of ``python -m jaxnav.train`` and ``python -m jaxnav.evaluate``: those commands parse the
command line, read the parsed config's ``task: robot`` and call :func:`train` or :func:`evaluate` here."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from jaxnav.robot.config import RobotConfig


def train(cfg: RobotConfig, out: Path, resume: bool = False, quiet: bool = False) -> int:
    """Train a robot run (``resume``: from the last checkpoint in ``out``): data, LSTM, run folder; prints the
    accuracy."""
    from jaxnav.robot.training import accuracy_line, run

    summary = run(cfg, out, progress=not quiet, resume=resume)
    print(accuracy_line(summary))
    print(f"run folder: {out}  ({summary['seconds']:.1f} s); next: python -m jaxnav.evaluate --run {out}")
    return 0


def beam_counts(text: str) -> tuple[int, ...]:
    """A ``--beams`` argument: comma-separated scanner beam counts, each an integer in 8..lidar.MAX_BEAMS."""
    from jaxnav.robot.lidar import MAX_BEAMS

    out = []
    for part in text.split(","):
        try:
            b = int(part.strip())
        except ValueError:
            b = None
        if b is None or not 8 <= b <= MAX_BEAMS:
            raise argparse.ArgumentTypeError(f"{text!r}: {part.strip()!r} is not a beam count (an integer in "
                                             f"8..{MAX_BEAMS}; each of the 8 sections needs a beam)")
        out.append(b)
    return tuple(out)


def evaluate(run: Path, problems_per_bin: int | None, seed: int | None, plots: bool, as_json: bool,
             command: str, beams: tuple[int, ...] = ()) -> int:
    """Evaluate a robot run online; writes results.md, results.json and eval/*.png into it; prints the rates.
    ``beams``: also the same trials with scanners of these beam counts."""
    from jaxnav.robot.evaluation import evaluate_run

    payload = evaluate_run(run, problems_per_bin, seed, plots=plots, command=command, beams=beams)
    for label, s in payload["summary"].items():
        rate = "n/a" if s["rate"] is None else f"{100 * s['rate']:.1f}%"
        print(f"success {label}: {s['successes']}/{s['problems']} = {rate} "
              f"(95% Wilson {100 * s['wilson_low']:.1f}-{100 * s['wilson_high']:.1f}%)")
    for r in payload["bins"]:
        rate = "n/a" if r["rate"] is None else f"{100 * r['rate']:.0f}%"
        print(f"  {r['from_m']:g}-{r['to_m']:g} m: {r['successes']}/{r['problems']} = {rate}")
    for row in payload.get("scanners", []):
        print(f"{row['beams']} beams: " + ", ".join(
            f"success {label} {s['successes']}/{s['problems']} = "
            + ("n/a" if s["rate"] is None else f"{100 * s['rate']:.1f}%")
            + f" ({100 * s['wilson_low']:.1f}-{100 * s['wilson_high']:.1f}%)" for label, s in row["summary"].items()))
    print(f"wrote {run / 'results.md'} and {run / 'results.json'}"
          + (f" and {len(payload['files'])} pictures under {run / 'eval'}" if payload["files"] else ""))
    if as_json:
        line = {"task": "robot", "summary": payload["summary"], "bins": payload["bins"]}
        if "scanners" in payload:
            line["scanners"] = payload["scanners"]
        print(json.dumps(line, allow_nan=False))
    return 0
