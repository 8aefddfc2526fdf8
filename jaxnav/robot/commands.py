"""The robot task's command lines, reached through ``python -m jaxnav.train --config configs/robot.yaml``
and ``python -m jaxnav.evaluate --run RUN`` (they dispatch here on ``task: robot``)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from jaxnav.cli import ConfigArgumentParser, assignment, positive_int
from jaxnav.errors import ConfigError, cli_main


def build_train_parser() -> argparse.ArgumentParser:
    """The robot ``python -m jaxnav.train`` parser (same flags as the grid one where they apply)."""
    p = ConfigArgumentParser(prog="python -m jaxnav.train",
                             description="Train the laser-scanner robot's LSTM on A* traces.")
    p.add_argument("--config", type=Path, required=True, help="a robot preset YAML (task: robot)")
    p.add_argument("--set", dest="sets", action="append", default=[], type=assignment, metavar="KEY=VALUE",
                   help="override a config field, e.g. train.epochs=3 (repeatable)")
    p.add_argument("--out", type=Path, help="run folder (default: runs/<name>-<timestamp>)")
    p.add_argument("--cache-dir", type=Path, help="dataset cache folder")
    p.add_argument("--no-eval", action="store_true", help="accepted for compatibility: the robot never evaluates here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


@cli_main
def train_main(argv: list[str] | None = None) -> int:
    """Train a robot run: data, LSTM, run folder; prints the accuracy."""
    from jaxnav.robot import config as C
    from jaxnav.robot.training import accuracy_line, run

    args = build_train_parser().parse_args(argv)
    if not args.config.is_file():
        raise ConfigError(f"{args.config}: no such config file")
    sets = list(args.sets) + ([f"data.cache_dir={args.cache_dir}"] if args.cache_dir is not None else [])
    cfg = C.load(args.config, sets)
    out = args.out if args.out is not None else Path("runs") / f"{cfg.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    summary = run(cfg, out, progress=not args.quiet)
    print(accuracy_line(summary))
    print(f"run folder: {out}  ({summary['seconds']:.1f} s); next: python -m jaxnav.evaluate --run {out}")
    return 0


def build_evaluate_parser() -> argparse.ArgumentParser:
    """The robot ``python -m jaxnav.evaluate`` parser."""
    p = ConfigArgumentParser(prog="python -m jaxnav.evaluate",
                             description="Online tests of a trained robot run.")
    p.add_argument("--run", type=Path, required=True, help="the run folder")
    p.add_argument("--problems-per-bin", type=positive_int, help="problems per distance bin (default: the config's)")
    p.add_argument("--seed", type=int, help="problem seed (default: the config's eval.seed)")
    p.add_argument("--no-plots", action="store_true", help="skip the pictures")
    p.add_argument("--beams", type=beam_counts, default=(), metavar="N,N,...",
                   help="also drive the same trials with scanners of these beam counts over [-90, +90) deg "
                        "(e.g. 180,360,720; the trained scanner has 720)")
    p.add_argument("--json", action="store_true", help="also print one JSON line of the summary")
    return p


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


@cli_main
def evaluate_main(argv: list[str] | None = None) -> int:
    """Evaluate a robot run online; writes results.md, results.json and eval/*.png into it."""
    from jaxnav.robot.evaluation import evaluate_run

    args = build_evaluate_parser().parse_args(argv)
    command = "python -m jaxnav.evaluate " + " ".join(sys.argv[1:] if argv is None else argv)
    payload = evaluate_run(args.run, args.problems_per_bin, args.seed, plots=not args.no_plots, command=command,
                           beams=args.beams)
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
    print(f"wrote {args.run / 'results.md'} and {args.run / 'results.json'}"
          + (f" and {len(payload['files'])} pictures under {args.run / 'eval'}" if payload["files"] else ""))
    if args.json:
        line = {"task": "robot", "summary": payload["summary"], "bins": payload["bins"]}
        if "scanners" in payload:
            line["scanners"] = payload["scanners"]
        print(json.dumps(line, allow_nan=False))
    return 0


def wants_robot_train(argv: list[str] | None) -> bool:
    """True where a ``python -m jaxnav.train`` command line's ``--config`` file says ``task: robot``."""
    from jaxnav.robot.config import is_robot_config

    argv = list(sys.argv[1:] if argv is None else argv)
    for i, a in enumerate(argv):
        path = argv[i + 1] if a == "--config" and i + 1 < len(argv) else (a[9:] if a.startswith("--config=") else None)
        if path:
            return is_robot_config(path)
    return False


def wants_robot_evaluate(argv: list[str] | None) -> bool:
    """True where a ``python -m jaxnav.evaluate`` command line's ``--run`` folder holds a ``task: robot`` config."""
    from jaxnav.robot.config import is_robot_config

    argv = list(sys.argv[1:] if argv is None else argv)
    for i, a in enumerate(argv):
        path = argv[i + 1] if a == "--run" and i + 1 < len(argv) else (a[6:] if a.startswith("--run=") else None)
        if path:
            return (Path(path) / "config.yaml").is_file() and is_robot_config(Path(path) / "config.yaml")
    return False
