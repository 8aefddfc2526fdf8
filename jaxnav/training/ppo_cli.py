"""``python -m jaxnav.training.ppo_cli`` (and ``python -m jaxnav.train --config X`` when X has ``algo: ppo``):
recurrent PPO from a supervised start, into a run folder that evaluates like any other.

A PPO preset (``configs/ppo.yaml``) is a YAML mapping: ``algo: ppo``, ``name``, ``supervised``
(a supervised preset trained first into ``RUN/supervised`` when no ``init`` is given),
``init`` (a supervised run folder to start from; ``scratch`` = fresh parameters of ``model``),
``init_model`` (which model of that run; default its first LSTM), ``model`` (the model from
scratch), ``maps`` (a Moving AI folder whose training split is used; null = the start's own
training maps: its ``data.mix`` mixture, else the generated default maps), ``protocol``
(strict | paper), ``seed``, ``chunk_updates`` (updates per jitted chunk: checkpoint and log period),
``keep_checkpoints``, ``max_seconds`` (stop early, the run folder still written), ``data`` (the pool: see
:func:`jaxnav.training.rl_env.build_data`) and ``ppo`` (:class:`~jaxnav.training.ppo.PPOSettings`).

The run folder: ``ppo.yaml`` (the resolved preset), ``config.yaml`` (a supervised-style config
naming the one trained model, so :func:`jaxnav.training.trainer.load_run` and ``python -m jaxnav.evaluate``
read it unchanged), ``models/NAME.msgpack`` (the actor's parameters, the supervised format;
the critic is not deployed), ``metrics.jsonl`` (one line per update), ``checkpoints/`` (Orbax:
the whole runner, so ``--resume`` after a kill continues bitwise) and ``summary.json``.

``--coordinator HOST:PORT --num-processes N --process-id I`` runs the same command as one of N processes
(``jax.distributed``): one program over every process's devices, each holding its share of the environments.
``ppo.num_devices: 0`` splits the CPU into one XLA device per core (unless ``XLA_FLAGS`` sets a count) and
uses every one that divides ``num_envs`` evenly.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import functools
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np
import yaml

from jaxnav.agents.models import ModelConfig, param_count
from jaxnav.cli import ConfigArgumentParser, nonneg_int, positive_int
from jaxnav.errors import ConfigError, JaxnavError, cli_main
from jaxnav.fileio import atomic_write_text
from jaxnav.sim.env import Protocol
from jaxnav.training import checkpoint as ckpt
from jaxnav.training import config as config_lib
from jaxnav.training import ppo as ppo_lib
from jaxnav.training import rl_env

DEFAULTS = {
    "algo": "ppo",
    "name": "ppo",
    "supervised": "configs/paper-lstm.yaml",
    "init": None,
    "init_model": None,
    "model": {"kind": "lstm"},
    "maps": None,
    "protocol": "strict",
    "seed": 0,
    "chunk_updates": 10,
    "keep_checkpoints": 3,
    "max_seconds": None,  # stop (and write the run folder) after the first chunk past this wall time
    "data": {"goals_per_map": 8, "starts_per_goal": 512, "min_length": 1.0, "max_length": 300.0,
             "field_dtype": "float32", "seed": 0},
    "ppo": {f.name: f.default for f in dataclasses.fields(ppo_lib.PPOSettings)},
}
# Fields a resumed run may change (they change no parameter).
RESUME_IGNORES = ("chunk_updates", "keep_checkpoints", "max_seconds", "ppo.num_updates")


# ---------------------------------------------------------------------------- the preset


def _merge(base: dict, over: dict, where: str) -> dict:
    out = copy.deepcopy(base)
    for key, value in (over or {}).items():
        if key not in base:
            raise ConfigError(f"{where}{key}: unknown key (known: {', '.join(base)})")
        if isinstance(base[key], dict) and key != "model":
            if not isinstance(value, dict):
                raise ConfigError(f"{where}{key}: expected a mapping")
            out[key] = _merge(base[key], value, f"{where}{key}.")
        else:
            out[key] = value
    return out


def _read_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: unreadable YAML: {getattr(err, 'problem', None) or err}") from None
    if data is not None and not isinstance(data, dict):
        raise ConfigError(f"{path}: a preset must be a mapping")
    return data or {}


def is_ppo_preset(path) -> bool:
    """Whether the YAML at ``path`` has the top-level key ``algo: ppo``."""
    try:
        return _read_yaml(Path(path)).get("algo") == "ppo"
    except ConfigError:
        return False


def wants_ppo(argv) -> bool:
    """Whether a ``python -m jaxnav.train`` command line is a PPO run (a ``--config`` with ``algo: ppo``,
    or ``--resume --out RUN`` of a PPO run folder)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    probe = argparse.ArgumentParser(add_help=False)
    probe.add_argument("--config")
    probe.add_argument("--out")
    args, _ = probe.parse_known_args(argv)
    if args.config is not None:
        return is_ppo_preset(args.config)
    return "--resume" in argv and args.out is not None and (Path(args.out) / "ppo.yaml").is_file()


def resolve(path=None, sets=(), base: dict | None = None) -> dict:
    """The validated preset dict: DEFAULTS, then ``base``, then the file at ``path``, then ``key=value`` sets."""
    cfg = _merge(DEFAULTS, base or {}, "")
    if path is not None:
        cfg = _merge(cfg, _read_yaml(Path(path)), f"{path}: ")
    for text in sets:
        if "=" not in text:
            raise ConfigError(f"--set {text!r}: expected key=value")
        key, value = text.split("=", 1)
        node = {}
        cur = node
        parts = key.strip().split(".")
        for p in parts[:-1]:
            cur = cur.setdefault(p, {})
        cur[parts[-1]] = yaml.safe_load(value)
        cfg = _merge(cfg, node, "--set ")
    if cfg["algo"] != "ppo":
        raise ConfigError(f"algo = {cfg['algo']!r}: this command runs algo: ppo")
    settings(cfg)
    model_of(cfg)
    protocol_of(cfg)
    return cfg


def settings(cfg: dict) -> ppo_lib.PPOSettings:
    """The :class:`PPOSettings` of a preset."""
    types = {f.name: type(f.default) for f in dataclasses.fields(ppo_lib.PPOSettings)}
    values = {}
    for k, v in cfg["ppo"].items():
        try:
            values[k] = types[k](v)
        except (TypeError, ValueError):
            raise ConfigError(f"ppo.{k} = {v!r}: expected {types[k].__name__}") from None
    return ppo_lib.PPOSettings(**values).validate()


def model_of(cfg: dict) -> ModelConfig:
    """The from-scratch model of a preset."""
    try:
        model = ModelConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in cfg["model"].items()})
        model.validate()
    except (TypeError, ValueError) as err:
        raise ConfigError(f"model: {err}") from None
    if model.kind == "mlp":
        raise ConfigError("model.kind = 'mlp': PPO here trains the recurrent agents (an LSTM kind)")
    return model


def protocol_of(cfg: dict) -> Protocol:
    """The protocol of a preset (strict or paper-masked: the policy always masks)."""
    name = cfg["protocol"]
    if name == "strict":
        return Protocol.strict()
    if name == "paper":
        return Protocol.paper(move_rule="masked")
    raise ConfigError(f"protocol = {name!r}: expected strict or paper")


# ---------------------------------------------------------------------------- inputs


def training_grids(maps: str | None, cache_dir: str | None = None):
    """The GridMaps of the training split: of a Moving AI folder, or of the generated maps."""
    from jaxnav.maps.mapio import load_pair

    if maps is not None:
        from jaxnav.data.streams import pick_split_maps

        if not Path(maps).is_dir():
            raise ConfigError(f"maps = {maps!r}: no such folder")
        paths = pick_split_maps(maps)["train"]
    else:
        from jaxnav.maps.generators import default_maps

        paths = default_maps(cache_dir, splits=("train",), progress=True)["train"]
    return [load_pair(p)[0] for p in paths]


def load_init(run_dir: str | Path, key: str | None):
    """``(run config, ModelConfig, actor params)`` of a supervised run's LSTM."""
    from jaxnav.training.runs import load_run

    run = load_run(run_dir)
    candidates = [m for m in run.config.models if (m.key == key if key else m.kind != "mlp")]
    if not candidates:
        raise JaxnavError(f"{run_dir}: no model {key!r}" if key else f"{run_dir}: no recurrent model to start from")
    model = candidates[0]
    return run.config, model, run.agents[model.key][1]


def _supervised_start(cfg: dict, out: Path, quiet: bool, log) -> Path:
    """The supervised run to start from: ``init``, or ``supervised`` trained now into ``out/supervised``."""
    if cfg["init"] is not None:
        return Path(cfg["init"])
    sup = out / "supervised"
    if (sup / "summary.json").is_file():
        return sup
    from jaxnav.training.trainer import run as train_run

    preset = Path(cfg["supervised"])
    if not preset.is_file():
        raise ConfigError(f"supervised = {str(preset)!r}: no such preset")
    log(f"training the supervised start {preset} into {sup}")
    sup_cfg = config_lib.resolve(preset)
    if cfg["maps"] is not None:
        data = dataclasses.replace(sup_cfg.data, maps=cfg["maps"])
        sup_cfg = config_lib.validate(dataclasses.replace(sup_cfg, data=data))
    train_run(sup_cfg, sup, resume=(sup / "checkpoints").exists(), progress=not quiet, log=log)
    return sup


# ---------------------------------------------------------------------------- the run


def _metric_lines(metrics: ppo_lib.Metrics, first_update: int, s: ppo_lib.PPOSettings, wall: float) -> list[dict]:
    host = {k: np.asarray(v) for k, v in metrics._asdict().items()}
    n = next(iter(host.values())).shape[0]
    lines = []
    for i in range(n):
        u = first_update + i + 1
        line = {"update": u, "env_steps": u * s.num_envs * s.num_steps}
        line.update({k: float(v[i]) for k, v in host.items()})
        line["wall_seconds"] = wall
        lines.append(line)
    return lines


def _read_lines(path: Path) -> list[dict]:
    try:
        return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    except FileNotFoundError:
        return []


def _differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        key = f"{prefix}{k}"
        if isinstance(a.get(k), dict) and isinstance(b.get(k), dict) and k != "model":
            out += _differences(a[k], b[k], f"{key}.")
        elif a.get(k) != b.get(k) and key not in RESUME_IGNORES:
            out.append(f"{key} is {a.get(k)!r} there but {b.get(k)!r} here")
    return out


def run(cfg: dict, out: str | Path, resume: bool = False, quiet: bool = False, log=None) -> dict:
    """Train with PPO as ``cfg`` says into run folder ``out``; returns the summary.

    With ``jax.distributed`` started (:func:`jaxnav.sim.distributed.initialize`), every process runs this with
    the same ``cfg`` and ``out`` (one folder, shared between machines): the environments are split over every
    process's ``ppo.num_devices`` devices, the checkpoints are written together (Orbax, each process its
    shards) and process 0 alone writes the other files and shows the progress bar.
    """
    from jaxnav.sim import distributed
    from jaxnav.training.config import Config
    from jaxnav.training.runs import model_file, save_params

    log = log or (lambda msg: print(msg, file=sys.stderr))
    t_start = time.perf_counter()
    writer = jax.process_index() == 0
    log = log if writer else (lambda msg: None)
    quiet = quiet or not writer
    out = Path(out)
    ck_dir = out / "checkpoints"
    if not resume and (ck_dir.exists() or (out / "summary.json").exists()):
        raise JaxnavError(f"{out}: already holds a run; pass --resume to continue it or choose another --out")
    if resume and (out / "ppo.yaml").is_file():
        saved = _merge(DEFAULTS, _read_yaml(out / "ppo.yaml"), f"{out / 'ppo.yaml'}: ")  # newer keys: defaults
        diffs = _differences(saved, cfg)
        if diffs:
            raise JaxnavError(f"{out}: checkpoint is from an incompatible config: {diffs[0]}")
    if jax.process_count() > 1 and cfg["init"] is None and not (out / "supervised" / "summary.json").is_file():
        raise ConfigError(f"{jax.process_count()} processes: train the supervised start first (python -m "
                          f"jaxnav.train --config {cfg['supervised']} --out RUN) and pass --init RUN, or "
                          f"--init scratch")
    distributed.barrier("jaxnav-ppo-checked")  # every process has looked at the folder before any writes
    out.mkdir(parents=True, exist_ok=True)
    if writer:
        atomic_write_text(out / "ppo.yaml", yaml.safe_dump(cfg, sort_keys=False))
    s = settings(cfg)
    protocol = protocol_of(cfg)

    if cfg["init"] == "scratch":
        base_cfg, model, init_actor = Config(), model_of(cfg), None
    else:
        base_cfg, model, init_actor = load_init(_supervised_start(cfg, out, quiet, log), cfg["init_model"])
    d = cfg["data"]
    maps = cfg["maps"]
    if maps is None and base_cfg.data.mix is not None:  # the start trained on a generated mixture: PPO too
        from jaxnav.maps.mixture import mixture_maps

        maps = str(mixture_maps(base_cfg.data.mix, base_cfg.data.mix_size, base_cfg.data.cache_dir))
    grids = training_grids(maps, base_cfg.data.cache_dir)
    data = rl_env.build_data(grids, int(d["goals_per_map"]), int(d["starts_per_goal"]), float(d["min_length"]),
                             float(d["max_length"]), int(d["seed"]), d["field_dtype"])
    log(f"pool: {data.pool.distance.shape[0]} problems on {len(grids)} maps; distance fields "
        f"{data.field_nbytes() / 2**20:.1f} MiB ({d['field_dtype']})")
    data_cfg = (base_cfg.data if cfg["maps"] is None
                else dataclasses.replace(base_cfg.data, maps=cfg["maps"], mix=None))
    run_cfg = config_lib.validate(Config(name=cfg["name"], data=data_cfg, train=base_cfg.train, models=(model,)))
    if writer:
        atomic_write_text(out / "config.yaml", config_lib.to_yaml(run_cfg))

    program = ppo_lib.make_train(model, s, protocol, data, init_actor)
    init = jax.jit(program.init, out_shardings=program.shardings)
    chunk = jax.jit(functools.partial(ppo_lib.run_updates, program), static_argnums=1)
    runner = init(jax.random.PRNGKey(int(cfg["seed"])))
    manager = ckpt.open_manager(ck_dir, int(cfg["keep_checkpoints"]))
    lines: list[dict] = []
    wall_before = 0.0
    if resume:
        last = ckpt.latest_step(manager)
        if last is not None:
            meta = ckpt.read_meta(manager, last)
            runner = ppo_lib.Runner(*ckpt.restore(manager, last, tuple(runner)))
            wall_before = float(meta["wall_seconds"])
            lines = [x for x in _read_lines(out / "metrics.jsonl") if x["update"] <= last]
            log(f"resuming {out} from update {last} of {s.num_updates}")
    done = int(distributed.host_value(runner.update))
    from tqdm import tqdm

    bar = tqdm(total=s.num_updates, initial=done, desc="ppo", unit="update", disable=quiet, file=sys.stderr,
               dynamic_ncols=True)
    try:
        while done < s.num_updates:
            n = min(int(cfg["chunk_updates"]), s.num_updates - done)
            runner, metrics = chunk(runner, n)
            wall = wall_before + time.perf_counter() - t_start
            new = _metric_lines(distributed.host_value(metrics), done, s, wall)
            lines += new
            done += n
            if writer:
                atomic_write_text(out / "metrics.jsonl", "".join(json.dumps(x) + "\n" for x in lines))
            ckpt.save(manager, done, tuple(runner), {"update": done, "wall_seconds": wall})
            bar.set_postfix_str(f"success {100 * new[-1]['success_rate']:.1f}% len {new[-1]['episode_length']:.0f}")
            bar.update(n)
            over = cfg["max_seconds"] is not None and wall >= float(cfg["max_seconds"])
            if distributed.agree(over):  # process 0's clock decides for all
                log(f"max_seconds = {cfg['max_seconds']} reached after {done} of {s.num_updates} updates")
                break
    finally:
        bar.close()
        manager.close()
    actor = distributed.host_value(runner.params["actor"])
    if writer:
        save_params(model_file(out, model.key), actor)
    last = lines[-1] if lines else {}
    summary = {"name": cfg["name"], "algo": "ppo", "model": model.key, "params": param_count(actor),
               "updates": done, "env_steps": done * s.num_envs * s.num_steps,
               "seconds": wall_before + time.perf_counter() - t_start,
               "final_success_rate": last.get("success_rate"), "final_episode_length": last.get("episode_length"),
               "init": None if cfg["init"] == "scratch" else str(_supervised_start(cfg, out, True, log)),
               "models": {model.key: {"kind": model.kind, "params": param_count(actor),
                                      "file": str(model_file(out, model.key).relative_to(out))}}}
    if writer:
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=1))
    distributed.barrier("jaxnav-ppo-written")
    return summary


def build_parser() -> argparse.ArgumentParser:
    """The PPO command's argument parser (the same flags as ``python -m jaxnav.train``, plus ``--init``)."""
    p = ConfigArgumentParser(prog="python -m jaxnav.train --config PPO_PRESET",
                             description="Recurrent PPO from a supervised start.")
    p.add_argument("--config", type=Path, help="a PPO preset YAML (algo: ppo)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a preset field, e.g. ppo.num_updates=50 (repeatable)")
    p.add_argument("--out", type=Path, help="run folder (default: runs/<name>-<timestamp>)")
    p.add_argument("--init", help="a supervised run folder to start from ('scratch': fresh parameters)")
    p.add_argument("--maps", help="train on the training split of this Moving AI folder")
    p.add_argument("--cache-dir", help="ignored here (kept for the shared command line)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--no-eval", action="store_true", help="skip the short online evaluation after training")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--coordinator", metavar="HOST:PORT",
                   help="run as one of --num-processes processes (jax.distributed, on CPU over TCP): the "
                        "environments are split over every process's ppo.num_devices devices, one gradient mean; "
                        "process 0 listens here and writes the run folder (shared by all)")
    p.add_argument("--num-processes", type=positive_int, default=1, metavar="N",
                   help="processes in the program (default 1; needs --coordinator when > 1)")
    p.add_argument("--process-id", type=nonneg_int, default=0, metavar="I", help="this process, 0..N-1 (default 0)")
    return p


def _split_cpu() -> None:
    """One XLA CPU device per core (``ppo.num_devices: 0`` then uses them all), unless ``XLA_FLAGS`` already sets
    a count: JAX reads the flag when it first starts its backends, which no command does before this point."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={os.cpu_count() or 1}".strip()


@cli_main
def main(argv: list[str] | None = None,
         post_eval: Callable[[Path, Callable[[str], None]], None] | None = None) -> int:
    """Train with PPO (see :func:`build_parser`); ``post_eval(run_dir, log)``, from the command layer, checks it."""
    args = build_parser().parse_args(argv)
    if args.resume and args.out is None:
        raise ConfigError("--resume needs --out RUN, the run folder to continue")
    if args.num_processes > 1 or args.coordinator is not None:
        if args.coordinator is None:
            raise ConfigError("--num-processes > 1 needs --coordinator HOST:PORT (process 0's address)")
        if args.out is None:
            raise ConfigError("--num-processes > 1 needs --out RUN: every process must name the same run folder")
        from jaxnav.sim.distributed import initialize

        initialize(args.coordinator, args.num_processes, args.process_id)
    base = None
    if args.resume and args.out is not None and (Path(args.out) / "ppo.yaml").is_file():
        base = _read_yaml(Path(args.out) / "ppo.yaml")
    sets = list(args.sets)
    if args.init is not None:
        sets.append(f"init={args.init}")
    if args.maps is not None:
        sets.append(f"maps={args.maps}")
    cfg = resolve(args.config, sets, base=base)
    if settings(cfg).num_devices == 0:
        _split_cpu()
    if args.out is None:
        import datetime

        args.out = Path("runs") / f"{cfg['name']}-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    summary = run(cfg, args.out, resume=args.resume, quiet=args.quiet)
    if args.process_id == 0:
        print(f"run folder: {args.out}  ({summary['updates']} updates, {summary['env_steps']} env steps, "
              f"{summary['seconds']:.1f} s, last success {summary['final_success_rate']})")
    if not args.no_eval and post_eval is not None:
        if args.num_processes > 1:
            if args.process_id == 0:
                print(f"(no short online check with {args.num_processes} processes: python -m jaxnav.evaluate "
                      f"--run {args.out})")
        else:
            post_eval(Path(args.out), print)
    return 0
