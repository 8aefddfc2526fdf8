"""``python -m jaxnav.train``: train what a config says into a run folder, then a short online check.

The command layer: it parses the command line, reads the preset (``--config``: a path or a preset name; on
``--resume`` without it, the run folder's own config), and dispatches on the parsed config's discriminator
(:func:`jaxnav.training.presets.kind_of`: ``task: robot``, ``algo: ppo``, ``algo: field-fit``, else supervised)
through :data:`TRAINERS`: supervised and DAgger :func:`jaxnav.training.trainer.run`, PPO
:func:`jaxnav.training.ppo_adapter.run`, the field's cost map :func:`jaxnav.training.fit.run`, the robot
:func:`jaxnav.robot.commands.train`. Unless ``--no-eval``,
the evaluator's :func:`jaxnav.evaluation.experiments.quick_evaluate` checks a new grid run folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path

from jaxnav.cli import ConfigArgumentParser, assignment, existing_folder, nonneg_int, positive_int
from jaxnav.errors import ConfigError, cli_main
from jaxnav.training import config as config_lib
from jaxnav.training import presets
from jaxnav.training.config import Config


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m jaxnav.train`` argument parser (every kind of run: supervised, PPO, robot)."""
    p = ConfigArgumentParser(prog="python -m jaxnav.train",
                             description="Train the paper's LSTM (and the MLP) on A* step streams, or what the "
                                         "preset says (algo: ppo: recurrent PPO; task: robot: the laser robot).")
    p.add_argument("--config", help="a preset: a YAML path or a preset name under configs/ (best, ppo, robot, ...; "
                                    "default: paper-lstm's settings)")
    p.add_argument("--set", dest="sets", action="append", default=[], type=assignment, metavar="KEY=VALUE",
                   help="override a config field, e.g. train.epochs=3 or models.lstm.hidden=16 (repeatable)")
    p.add_argument("--out", type=Path, help="run folder (default: runs/<name>-<timestamp>)")
    maps_folder = functools.partial(existing_folder, what="maps folder")
    p.add_argument("--maps", type=maps_folder, help="train on the Moving AI files in this folder")
    p.add_argument("--cache-dir", type=Path, help="dataset cache folder")
    p.add_argument("--init", help="PPO: a supervised run folder to start from ('scratch': fresh parameters)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--no-eval", action="store_true", help="skip the short online evaluation after training")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--coordinator", metavar="HOST:PORT",
                   help="PPO: run as one of --num-processes processes (jax.distributed, on CPU over TCP): the "
                        "environments are split over every process's ppo.num_devices devices, one gradient mean; "
                        "process 0 listens here and writes the run folder (shared by all)")
    p.add_argument("--num-processes", type=positive_int, default=1, metavar="N",
                   help="processes in the program (default 1; needs --coordinator when > 1)")
    p.add_argument("--process-id", type=nonneg_int, default=0, metavar="I", help="this process, 0..N-1 (default 0)")
    return p


def saved_config(out: Path | None) -> Path | None:
    """The config a run folder was started with (``ppo.yaml`` of a PPO run, ``fit.yaml`` of a field-fit run, else
    ``config.yaml``), or None."""
    if out is None:
        return None
    for name in ("ppo.yaml", "fit.yaml", "config.yaml"):
        if (Path(out) / name).is_file():
            return Path(out) / name
    return None


FLAG_DEFAULTS = {"--init": None, "--maps": None, "--coordinator": None, "--num-processes": 1, "--process-id": 0}


def _refuse(args, kind: str, *flags: str) -> None:
    """A one-line error for a flag (of :data:`FLAG_DEFAULTS`) given to a kind of run that does not take it."""
    for flag in flags:
        if getattr(args, flag.lstrip("-").replace("-", "_")) != FLAG_DEFAULTS[flag]:
            raise ConfigError(f"{flag}: not for a {kind} run (the config says what runs; see configs/README.md)")


def resolve_cli(args, source=None) -> Config:
    """The supervised config of a parsed command line (``source``: the preset; the saved one when resuming)."""
    cfg = config_lib.resolve(source if source is not None else args.config, args.sets)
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


def train_supervised(args, source) -> int:
    """A supervised (and DAgger) run."""
    from jaxnav.training.trainer import default_out, format_table, run

    _refuse(args, "supervised", "--init", "--coordinator", "--num-processes", "--process-id")
    cfg = resolve_cli(args, source)
    out = args.out if args.out is not None else default_out(cfg)
    summary = run(cfg, out, resume=args.resume, progress=not args.quiet)
    print(format_table(summary))
    print(f"run folder: {out}  ({summary['seconds']:.1f} s)")
    if not args.no_eval:
        _post_eval(Path(out), lambda msg: print(msg), progress=not args.quiet)
    return 0


def _split_cpu() -> None:
    """One XLA CPU device per core (``ppo.num_devices: 0`` then uses them all), unless ``XLA_FLAGS`` already sets
    a count: JAX reads the flag when it first starts its backends, which no command does before this point."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={os.cpu_count() or 1}".strip()


def train_ppo(args, source) -> int:
    """A recurrent PPO run (``algo: ppo``), on one process or as one of ``--num-processes``."""
    from jaxnav.training import ppo_adapter
    from jaxnav.training.harness import default_out

    if args.num_processes > 1 or args.coordinator is not None:
        if args.coordinator is None:
            raise ConfigError("--num-processes > 1 needs --coordinator HOST:PORT (process 0's address)")
        if args.out is None:
            raise ConfigError("--num-processes > 1 needs --out RUN: every process must name the same run folder")
        from jaxnav.sim.distributed import initialize

        initialize(args.coordinator, args.num_processes, args.process_id)
    sets = list(args.sets)
    if args.init is not None:
        sets.append(f"init={args.init}")
    if args.maps is not None:
        sets.append(f"maps={args.maps}")
    cfg = config_lib.resolve_ppo(source, sets)
    if cfg.ppo.num_devices == 0:
        _split_cpu()
    out = args.out if args.out is not None else default_out(cfg.name)
    summary = ppo_adapter.run(cfg, out, resume=args.resume, quiet=args.quiet)
    if args.process_id == 0:
        print(f"run folder: {out}  ({summary['updates']} updates, {summary['env_steps']} env steps, "
              f"{summary['seconds']:.1f} s, last success {summary['final_success_rate']})")
    if not args.no_eval:
        if args.num_processes > 1:
            if args.process_id == 0:
                print(f"(no short online check with {args.num_processes} processes: python -m jaxnav.evaluate "
                      f"--run {out})")
        else:
            _post_eval(Path(out), print)
    return 0


def train_robot(args, source) -> int:
    """A laser-scanner robot run (``task: robot``)."""
    from jaxnav.robot import commands as robot_commands
    from jaxnav.robot import config as robot_config
    from jaxnav.training.harness import default_out

    _refuse(args, "robot", "--init", "--maps", "--coordinator", "--num-processes", "--process-id")
    sets = list(args.sets) + ([f"data.cache_dir={args.cache_dir}"] if args.cache_dir is not None else [])
    cfg = robot_config.load(source, sets)
    out = args.out if args.out is not None else default_out(cfg.name)
    return robot_commands.train(cfg, out, resume=args.resume, quiet=args.quiet)


def _data_sets(args) -> list[str]:
    """``--set`` assignments with ``--maps`` and ``--cache-dir`` as the config's ``data.maps`` / ``data.cache_dir``
    (the trainers on the training maps without datasets: field-fit, occupancy)."""
    sets = list(args.sets)
    if args.maps is not None:
        sets.append(f"data.maps={args.maps}")
    if args.cache_dir is not None:
        sets.append(f"data.cache_dir={args.cache_dir}")
    return sets


def train_fit(args, source) -> int:
    """Fitting the field's learned cost map (``algo: field-fit``)."""
    from jaxnav.training import fit
    from jaxnav.training.harness import default_out

    _refuse(args, "field-fit", "--init", "--coordinator", "--num-processes", "--process-id")
    sets = _data_sets(args)
    cfg = config_lib.resolve_fit(source, sets)
    _split_cpu()  # the candidates' rollouts spread their problems over every core (agents are independent)
    out = args.out if args.out is not None else default_out(cfg.name)
    summary = fit.run(cfg, out, resume=args.resume, quiet=args.quiet)
    print(fit.weights_yaml(summary["unknown_cost"]), end="")
    print(f"run folder: {out}  ({summary['generations']} generations, {summary['seconds']:.1f} s, last fitness "
          f"{summary['last_fitness']:.3f}, success at 2x {summary['last_success_2x']:.3f})")
    return 0


def train_occupancy(args, source) -> int:
    """The occupancy network (``algo: occupancy``)."""
    from jaxnav.training import occupancy
    from jaxnav.training.harness import default_out

    _refuse(args, "occupancy", "--init", "--coordinator", "--num-processes", "--process-id")
    sets = _data_sets(args)
    cfg = config_lib.resolve_occupancy(source, sets)
    out = args.out if args.out is not None else default_out(cfg.name)
    summary = occupancy.run(cfg, out, resume=args.resume, quiet=args.quiet)
    val = summary["val"] or {}
    scores = ", ".join(f"{k} {v['log_loss']:.4f} / {v['brier']:.4f}" for k, v in val.items() if v["cells"])
    print(f"validation log loss / Brier on unknown cells: {scores}")
    print(f"run folder: {out}  ({summary['updates']} updates, {summary['weights']} weights, "
          f"{summary['seconds']:.1f} s)")
    return 0


TRAINERS: dict[str, Callable] = {"supervised": train_supervised, "ppo": train_ppo, "field-fit": train_fit,
                                 "occupancy": train_occupancy, "robot": train_robot}


@cli_main
def main(argv: list[str] | None = None) -> int:
    """``python -m jaxnav.train``: see :func:`build_parser`."""
    args = build_parser().parse_args(argv)
    if args.resume and args.out is None:
        raise ConfigError("--resume needs --out RUN, the run folder to continue")
    source = args.config
    if source is None and args.resume:
        source = saved_config(args.out)
    if source is None:
        return TRAINERS["supervised"](args, None)
    kind, _, path = presets.read_kind(source)
    return TRAINERS[kind](args, path)


if __name__ == "__main__":
    sys.exit(main())
