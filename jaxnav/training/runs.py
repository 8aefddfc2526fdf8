"""The run folder: where a training run's config, metrics, summary and parameters live.

The format is written down in ``docs/run-folder.md``. This module reads and writes it and
nothing else: it imports no layer above training (no evaluation, no reporting, no commands).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from jaxnav.agents.config import ModelConfig
from jaxnav.agents.networks import make_policy, param_shapes
from jaxnav.agents.registry import Agent
from jaxnav.errors import JaxnavError
from jaxnav.fileio import atomic_write_bytes
from jaxnav.fileio import read_jsonl as read_metrics  # the epoch lines of a metrics.jsonl
from jaxnav.training import config as config_lib
from jaxnav.training.config import Config


@dataclasses.dataclass(frozen=True)
class Run:
    """A finished run folder: its config, summary, metrics and trained agents."""

    path: Path
    config: Config
    summary: dict
    metrics: list[dict]
    agents: dict[str, Agent]  # model name -> the trained agent (its policy and parameters)

    @property
    def model_configs(self) -> dict[str, ModelConfig]:
        """Model name -> its ModelConfig."""
        return {m.model_key: m for m in self.config.models}


def model_file(run_dir: Path, key: str) -> Path:
    """Where the final parameters of model ``key`` are written."""
    return Path(run_dir) / "models" / f"{key}.msgpack"


def save_params(path: Path, params) -> None:
    """Write a parameter pytree as Flax msgpack, atomically."""
    atomic_write_bytes(path, serialization.to_bytes(jax.device_get(params)))


def load_params(path: Path, model_cfg: ModelConfig):
    """Read the parameters of ``model_cfg`` written by :func:`save_params` (structure and shapes checked)."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise JaxnavError(f"{path}: parameters of model {model_cfg.model_key!r} not found (incomplete run?)") from None
    what = f"{path}: not the parameters of model {model_cfg.model_key!r} ({model_cfg.kind})"
    try:
        params = serialization.msgpack_restore(data)
    except Exception as err:
        raise JaxnavError(f"{what}: {str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
    template = param_shapes(model_cfg)
    if jax.tree_util.tree_structure(params) != jax.tree_util.tree_structure(template):
        raise JaxnavError(f"{what}: different layers")
    for a, b in zip(jax.tree_util.tree_leaves(params), jax.tree_util.tree_leaves(template)):
        if np.shape(a) != tuple(b.shape):
            raise JaxnavError(f"{what}: a {np.shape(a)} array where {tuple(b.shape)} was expected")
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float32), params)


def load_run(run_dir: str | Path) -> Run:
    """Read a finished run folder; a one-line JaxnavError when it is missing or incomplete."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise JaxnavError(f"{run_dir}: no such run folder")
    cfg_path = run_dir / "config.yaml"
    if not cfg_path.is_file():
        raise JaxnavError(f"{run_dir}: not a run folder (no config.yaml)")
    cfg = config_lib.load_yaml(cfg_path)
    summary_path = run_dir / "summary.json"
    try:
        summary = json.loads(summary_path.read_text())
    except FileNotFoundError:
        raise JaxnavError(f"{run_dir}: incomplete run (no summary.json; resume it with --resume)") from None
    except ValueError as err:
        raise JaxnavError(f"{summary_path}: unreadable JSON: {err}") from None
    agents = {m.model_key: Agent(m.model_key, make_policy(m), load_params(model_file(run_dir, m.model_key), m), run_dir)
              for m in cfg.models}
    return Run(path=run_dir, config=cfg, summary=summary, metrics=read_metrics(run_dir / "metrics.jsonl"),
               agents=agents)


