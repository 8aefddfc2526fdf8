"""The robot task's halves of ``python -m jaxnav.train`` and ``python -m jaxnav.evaluate``: those commands parse the
command line, read the parsed config's ``task: robot`` and call :func:`train` or :func:`evaluate` here."""

from __future__ import annotations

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


def evaluate(run: Path, problems_per_bin: int | None, seed: int | None, plots: bool, as_json: bool,
             command: str) -> int:
    """Evaluate a robot run online; writes results.md, results.json and eval/*.png into it; prints the rates."""
    from jaxnav.robot.evaluation import evaluate_run

    payload = evaluate_run(run, problems_per_bin, seed, plots=plots, command=command)
    for label, s in payload["summary"].items():
        rate = "n/a" if s["rate"] is None else f"{100 * s['rate']:.1f}%"
        print(f"success {label}: {s['successes']}/{s['problems']} = {rate} "
              f"(95% Wilson {100 * s['wilson_low']:.1f}-{100 * s['wilson_high']:.1f}%)")
    for r in payload["bins"]:
        rate = "n/a" if r["rate"] is None else f"{100 * r['rate']:.0f}%"
        print(f"  {r['from_m']:g}-{r['to_m']:g} m: {r['successes']}/{r['problems']} = {rate}")
    print(f"wrote {run / 'results.md'} and {run / 'results.json'}"
          + (f" and {len(payload['files'])} pictures under {run / 'eval'}" if payload["files"] else ""))
    if as_json:
        print(json.dumps({"task": "robot", "summary": payload["summary"], "bins": payload["bins"]}, allow_nan=False))
    return 0
