"""Recurrent PPO as a harness plan: a supervised start, the problem pool, :mod:`jaxnav.training.ppo`'s program.

The preset is a :class:`~jaxnav.training.config.PPOConfig` (``algo: ppo``; ``configs/ppo/ppo.yaml``):
``supervised`` (a supervised preset trained first into ``RUN/supervised`` when no ``init`` is given), ``init``
(a supervised run folder to start from; ``scratch`` = fresh parameters of ``model``), ``init_model`` (which
model of that run; default its first recurrent one), ``maps`` (a Moving AI folder whose training split is
used; null = the start's own training maps: its ``data.mix`` mixture, else the generated default maps),
``protocol``, ``seed``, ``chunk_updates`` (updates per jitted chunk: checkpoint and log period),
``keep_checkpoints``, ``max_seconds``, ``data`` (the pool: :func:`jaxnav.sim.gymnax_env.build_params`) and
``ppo`` (:class:`~jaxnav.training.ppo.PPOSettings`).

This module only connects them: the host loop, checkpoints, resume, metrics and progress bar are
:func:`jaxnav.training.harness.train`'s. The run folder: ``ppo.yaml`` (the resolved preset), ``config.yaml``
(a supervised-style config naming the one trained model, so :func:`jaxnav.training.runs.load_run` and
``python -m jaxnav.evaluate`` read it unchanged), ``models/NAME.msgpack`` (the actor; the critic is not
deployed), ``metrics.jsonl`` (one line per update), ``checkpoints/`` (Orbax: the whole runner, so
``--resume`` after a kill continues bitwise) and ``summary.json``.

With ``jax.distributed`` started (:func:`jaxnav.sim.distributed.initialize`), every process runs :func:`run`
with the same config and folder: the environments are split over every process's devices, the checkpoints
are written together (each process its shards) and process 0 alone writes the other files.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from jaxnav.agents.networks import param_count
from jaxnav.errors import ConfigError, JaxnavError
from jaxnav.fileio import atomic_write_text
from jaxnav.sim import gymnax_env as environment
from jaxnav.sim.rules import Protocol
from jaxnav.training import config as config_lib
from jaxnav.training import harness, presets
from jaxnav.training import ppo as ppo_lib
from jaxnav.training.config import Config, PPOConfig

# Fields a resumed run may change (they change no parameter).
RESUME_IGNORES = ("chunk_updates", "keep_checkpoints", "max_seconds", "ppo.num_updates")


def protocol_of(name: str) -> Protocol:
    """The protocol a preset names (strict or paper-masked: the policy always masks)."""
    return Protocol.strict() if name == "strict" else Protocol.paper(move_rule="masked")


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
    return run.config, model, run.agents[model.key].params


def supervised_start(cfg: PPOConfig, out: Path, quiet: bool, log) -> Path:
    """The supervised run to start from: ``init``, or ``supervised`` trained now into ``out/supervised``."""
    if cfg.init is not None:
        return Path(cfg.init)
    sup = out / "supervised"
    if (sup / "summary.json").is_file():
        return sup
    from jaxnav.training.trainer import run as train_run

    try:
        preset = presets.find_preset(cfg.supervised)
    except ConfigError:
        raise ConfigError(f"supervised = {cfg.supervised!r}: no such preset") from None
    log(f"training the supervised start {preset} into {sup}")
    sup_cfg = config_lib.resolve(preset)
    if cfg.maps is not None:
        data = dataclasses.replace(sup_cfg.data, maps=cfg.maps)
        sup_cfg = config_lib.validate(dataclasses.replace(sup_cfg, data=data))
    train_run(sup_cfg, sup, resume=(sup / "checkpoints").exists(), progress=not quiet, log=log)
    return sup


def metric_lines(metrics: ppo_lib.Metrics, first_update: int, s: ppo_lib.PPOSettings, wall: float) -> list[dict]:
    """One metrics line per update of a chunk's host ``metrics`` (arrays [n])."""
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


# ---------------------------------------------------------------------------- the plan and the run


RUNNER_FORMAT = 2  # 2: the environment state carries its cell's potential, legal moves and observation (NavState)


def check_runner_format(meta: dict, where: str) -> None:
    """A one-line error for a PPO checkpoint whose runner this code cannot read (written by an earlier jaxnav)."""
    found = int(meta.get("runner_format", 1))
    if found != RUNNER_FORMAT:
        raise ConfigError(f"{where}: a PPO checkpoint of runner format {found} (this jaxnav writes {RUNNER_FORMAT}: "
                          f"the environment state changed); resume it with the jaxnav that wrote it, or train into "
                          f"a new run folder")


def ppo_plan(cfg: PPOConfig, program: ppo_lib.Program, files: dict[str, str]) -> harness.Plan:
    """The harness plan of PPO: units are updates, ``chunk_updates`` per jitted call, a checkpoint after each."""
    from jaxnav.sim import distributed

    s = cfg.ppo
    init = jax.jit(program.init, out_shardings=program.shardings)
    chunk = jax.jit(functools.partial(ppo_lib.run_updates, program), static_argnums=1)

    def advance(runner, done: int, wall: Callable[[], float]):
        n = min(cfg.chunk_updates, s.num_updates - done)
        runner, metrics = chunk(runner, n)
        new = metric_lines(distributed.host_value(metrics), done, s, wall())
        return runner, n, new, f"success {100 * new[-1]['success_rate']:.1f}% len {new[-1]['episode_length']:.0f}"

    return harness.Plan(
        total=s.num_updates, init=lambda: init(jax.random.PRNGKey(cfg.seed)), advance=advance, tree=tuple,
        untree=lambda runner, tree, meta: ppo_lib.Runner(*tree),
        meta=lambda runner, done: {"update": done, "runner_format": RUNNER_FORMAT}, check=check_runner_format,
        checkpoint_due=lambda done: True, step_key="update", desc="ppo", unit="update",
        keep_checkpoints=cfg.keep_checkpoints, max_seconds=cfg.max_seconds, agree=distributed.agree, files=files)


def run(cfg: PPOConfig, out: str | Path, resume: bool = False, quiet: bool = False, log=None) -> dict:
    """Train with PPO as ``cfg`` says into run folder ``out``; returns the summary (every process: the same)."""
    from jaxnav.sim import distributed
    from jaxnav.training.runs import model_file, save_params

    log = log or (lambda msg: print(msg, file=sys.stderr))
    writer = jax.process_index() == 0
    log = log if writer else (lambda msg: None)
    quiet = quiet or not writer
    out = Path(out)
    harness.guard(out, resume)
    if resume and (out / "ppo.yaml").is_file():  # older folders' missing keys read as the defaults
        harness.check_compatible(config_lib.resolve_ppo(out / "ppo.yaml"), cfg, RESUME_IGNORES, str(out))
    if jax.process_count() > 1 and cfg.init is None and not (out / "supervised" / "summary.json").is_file():
        raise ConfigError(f"{jax.process_count()} processes: train the supervised start first (python -m "
                          f"jaxnav.train --config {cfg.supervised} --out RUN) and pass --init RUN, or --init scratch")
    distributed.barrier("jaxnav-ppo-checked")  # every process has looked at the folder before any writes
    out.mkdir(parents=True, exist_ok=True)
    if writer:
        atomic_write_text(out / "ppo.yaml", presets.to_yaml(cfg))  # first: a kill in the supervised stage resumes
    s = cfg.ppo
    start = None if cfg.init == "scratch" else supervised_start(cfg, out, quiet, log)
    if start is None:
        base_cfg, model, init_actor = Config(), cfg.model, None
    else:
        base_cfg, model, init_actor = load_init(start, cfg.init_model)
    d = cfg.data
    maps = cfg.maps
    if maps is None and base_cfg.data.mix is not None:  # the start trained on a generated mixture: PPO too
        from jaxnav.maps.mixture import mixture_maps

        maps = str(mixture_maps(base_cfg.data.mix, base_cfg.data.mix_size, base_cfg.data.cache_dir))
    grids = training_grids(maps, base_cfg.data.cache_dir)
    data = environment.build_params(grids, d.goals_per_map, d.starts_per_goal, d.min_length, d.max_length, d.seed,
                             d.field_dtype)
    log(f"pool: {data.pool.distance.shape[0]} problems on {len(grids)} maps; distance fields "
        f"{data.field_nbytes() / 2**20:.1f} MiB ({d.field_dtype})")
    data_cfg = base_cfg.data if cfg.maps is None else dataclasses.replace(base_cfg.data, maps=cfg.maps, mix=None)
    run_cfg = config_lib.validate(Config(name=cfg.name, data=data_cfg, train=base_cfg.train, models=(model,)))

    program = ppo_lib.make_train(model, s, protocol_of(cfg.protocol), data, init_actor)
    plan = ppo_plan(cfg, program, {"config.yaml": config_lib.to_yaml(run_cfg)})
    result = harness.train(plan, out, resume=resume, progress=not quiet, log=log, writer=writer)
    actor = distributed.host_value(result.state.params["actor"])
    if writer:
        save_params(model_file(out, model.key), actor)
    last = result.lines[-1] if result.lines else {}
    done = result.done
    summary = {"name": cfg.name, "algo": "ppo", "model": model.key, "params": param_count(actor),
               "updates": done, "env_steps": done * s.num_envs * s.num_steps, "seconds": result.wall(),
               "final_success_rate": last.get("success_rate"), "final_episode_length": last.get("episode_length"),
               "init": None if start is None else str(start),
               "models": {model.key: {"kind": model.kind, "params": param_count(actor),
                                      "file": str(model_file(out, model.key).relative_to(out))}}}
    if writer:
        harness.write_summary(out, summary)
    distributed.barrier("jaxnav-ppo-written")
    return summary
