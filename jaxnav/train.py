"""``python -m jaxnav.train``: train the models of a config into a run folder, then a short online check.

The command layer: it parses the command line, resolves the typed config, calls
:func:`jaxnav.training.trainer.run` and, unless ``--no-eval``, the evaluator's
:func:`jaxnav.evaluation.experiments.quick_evaluate` on the new run folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
from collections.abc import Callable
from pathlib import Path

from jaxnav.cli import ConfigArgumentParser, assignment, existing_folder
from jaxnav.errors import ConfigError, cli_main
from jaxnav.robot import commands as robot_commands
from jaxnav.training import config as config_lib
from jaxnav.training import ppo_cli
from jaxnav.training.config import Config
from jaxnav.training.trainer import default_out, format_table, run


def _existing_file(text: str) -> Path:
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text}: no such config file")
    return path


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m jaxnav.train`` argument parser."""
    p = ConfigArgumentParser(prog="python -m jaxnav.train",
                             description="Train the paper's LSTM (and the MLP) on A* step streams.")
    p.add_argument("--config", type=_existing_file, help="a preset YAML (default: configs/paper-lstm.yaml's settings)")
    p.add_argument("--set", dest="sets", action="append", default=[], type=assignment, metavar="KEY=VALUE",
                   help="override a config field, e.g. train.epochs=3 or models.lstm.hidden=16 (repeatable)")
    p.add_argument("--out", type=Path, help="run folder (default: runs/<name>-<timestamp>)")
    maps_folder = functools.partial(existing_folder, what="maps folder")
    p.add_argument("--maps", type=maps_folder, help="train on the Moving AI files in this folder")
    p.add_argument("--cache-dir", type=Path, help="dataset cache folder")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--no-eval", action="store_true", help="skip the short online evaluation after training")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def resolve_cli(args) -> Config:
    """The config of a parsed command line (the saved one when resuming without --config)."""
    base = None
    if args.resume and args.config is None and args.out is not None and (Path(args.out) / "config.yaml").is_file():
        base = config_lib.load_yaml(Path(args.out) / "config.yaml")
    cfg = config_lib.resolve(args.config, args.sets, base=base)
    data_changes = {}
    if args.maps is not None:
        data_changes["maps"] = str(args.maps)
    if args.cache_dir is not None:
        data_changes["cache_dir"] = str(args.cache_dir)
    if data_changes:
        cfg = config_lib.validate(dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, **data_changes)))
    if cfg.data.maps is not None and not Path(cfg.data.maps).is_dir():
        raise ConfigError(f"data.maps = {cfg.data.maps!r}: no such maps folder")
    return cfg


def _post_eval(out: Path, log: Callable[[str], None], progress: bool = True) -> None:
    """A short online evaluation of the new run (:func:`jaxnav.evaluation.experiments.quick_evaluate`)."""
    from jaxnav.evaluation.experiments import quick_evaluate  # jax and the evaluator load only when needed

    log(quick_evaluate(out, progress=progress))


@cli_main
def main(argv: list[str] | None = None) -> int:
    """``python -m jaxnav.train``: see :func:`build_parser`."""
    if robot_commands.wants_robot_train(argv):  # a `task: robot` config: the laser-scanner robot (issue 12)
        return robot_commands.train_main(argv)
    if ppo_cli.wants_ppo(argv):  # an `algo: ppo` config (or --resume of a PPO run): recurrent PPO (issue 11)
        return ppo_cli.main(argv, post_eval=_post_eval)
    args = build_parser().parse_args(argv)
    if args.resume and args.out is None:
        raise ConfigError("--resume needs --out RUN, the run folder to continue")
    cfg = resolve_cli(args)
    out = args.out if args.out is not None else default_out(cfg)
    summary = run(cfg, out, resume=args.resume, progress=not args.quiet)
    print(format_table(summary))
    print(f"run folder: {out}  ({summary['seconds']:.1f} s)")
    if not args.no_eval:
        _post_eval(Path(out), lambda msg: print(msg), progress=not args.quiet)
    return 0


if __name__ == "__main__":
    sys.exit(main())
