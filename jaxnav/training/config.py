"""The typed configurations of the grid trainers: supervised (+ DAgger) :class:`Config` and :class:`PPOConfig`.

Read at the entry point only (``python -m jaxnav.train``); everything below it takes plain
values. A preset YAML holds only the fields it changes (or starts from another with ``base:``); the rest keep
the defaults here. Loading, ``base:``, ``--set`` and the errors are :mod:`jaxnav.training.presets`'s, shared
with the robot's config. Every bad key, type or value raises :class:`~jaxnav.errors.ConfigError` naming it.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from jaxnav.agents.config import ModelConfig
from jaxnav.agents.occupancy import OccupancyConfig
from jaxnav.agents.window import WindowConfig
from jaxnav.data.streams import LABELS
from jaxnav.errors import ConfigError
from jaxnav.training import presets
from jaxnav.training.ppo import PPOSettings
from jaxnav.training.presets import differences, to_dict, to_yaml  # noqa: F401  (this module's names too)

OPTIMIZERS = ("adadelta", "adam")
SCHEDULES = ("constant", "cosine")
LOSSES = ("full", "masked")


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """Where the Table I datasets come from (see :mod:`jaxnav.data.streams`)."""

    maps: str | None = None  # Moving AI folder to train on; None = the embedded generated maps
    mix: str | None = None  # generated mixture "KIND[-PARAM]:COUNT,..." (jaxnav.maps.mixture), built into the cache
    mix_size: int = 256  # side of the mixture's maps
    cache_dir: str | None = None  # dataset cache; None = the dataset module's default
    # action label source: field (distance-field tie-break) | astar (the A* path) | wastar (weighted A* x25,
    # the authors' teacher)
    label: str = "wastar"
    train_steps: int = 102400  # Table I: training set size (steps)
    val_steps: int = 10240  # Table I: validation set size (steps)
    max_path_length: float = 300.0  # Table I: longest optimal path kept
    seed: int = 0  # dataset sampling seed (separate from the training seed)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Table II and the loop around it."""

    seed: int = 0  # the one seed of parameter init and shuffling
    seq_len: int = 512  # Table II: time sequence length (steps)
    batch_size: int = 4  # sequences per update
    epochs: int = 150  # passes over the training sequences (per model)
    optimizer: str = "adam"  # adadelta (Table II's; preset paper-adadelta) | adam (the default: much faster)
    learning_rate: float = 0.05  # Table II's 0.1 is for Adadelta
    rho: float = 0.95  # Table II "momentum": Adadelta's decay
    adadelta_eps: float = 1e-6  # Adadelta's epsilon (Caffe's "delta"; not given in Table II)
    schedule: str = "cosine"  # constant | cosine (decay to 0 over all updates)
    l1: float = 1e-5  # Table II: L1 weight regularization
    checkpoint_every: int = 10  # epochs between checkpoints (and after the last epoch of each model)
    keep_checkpoints: int = 3  # how many checkpoints to keep
    target_accuracy: float = 0.886  # the paper's validation accuracy: the run logs when it is reached
    loss: str = "full"  # full: cross-entropy over all 8 moves; masked: over the legal moves only (ranges > 0)
    # true: training sequences hold whole paths (padding instead of cutting a path at a sequence start, so a carry
    # or map memory is never emptied mid-path; paths longer than seq_len are still cut); the val stream is not
    align_paths: bool = False


# jaxnav.planning.teacher.TEACHERS (host), and "window": the device teacher (jaxnav.training.device_teacher)
DAGGER_TEACHERS = ("field", "dstar-lite", "replan-astar", "window")
DAGGER_MIXINGS = ("problem", "step")  # jaxnav.training.device_teacher.MIXINGS


@dataclasses.dataclass(frozen=True)
class DaggerConfig:
    """DAgger rounds after the supervised epochs (:mod:`jaxnav.training.dagger`); ``rounds: 0`` = none."""

    rounds: int = 0  # DAgger rounds after the supervised epochs (0: plain supervised training)
    problems: int = 2000  # training-map problems rolled out per round
    beta: float = 0.5  # round 1's teacher probability: a problem is executed by the teacher with probability beta
    beta_decay: float = 0.5  # beta of round i (1-based) = beta * beta_decay ** (i - 1)
    # field (full map) | dstar-lite | replan-astar (on the agent's own knowledge map) | window (the free-space
    # planner on the agent's knowledge window, on device: jaxnav.training.device_teacher)
    teacher: str = "dstar-lite"
    mixing: str = "problem"  # problem: a coin per problem; step: a coin per step (teacher: window only)
    window: WindowConfig = WindowConfig(size=32, sweeps=4)  # teacher: window: its window and sweeps
    epochs: int = 10  # training epochs over the aggregated data per round
    learning_rate: float = 0.01  # each round's Adam rate (cosine-decayed over the round)
    max_steps: int = 0  # keep at most this many aggregated DAgger steps (newest kept; 0: no limit)
    seed: int = 0  # problem draws and beta coin flips


@dataclasses.dataclass(frozen=True)
class Config:
    """A whole run: a name, the data, the training settings and the models to train."""

    name: str = "paper-lstm"
    data: DataConfig = DataConfig()
    train: TrainConfig = TrainConfig()
    dagger: DaggerConfig = DaggerConfig()
    models: tuple[ModelConfig, ...] = (ModelConfig(kind="lstm"), ModelConfig(kind="mlp"))

    def model(self, key: str) -> ModelConfig:
        """The model named ``key``."""
        for m in self.models:
            if m.model_key == key:
                return m
        raise ConfigError(f"no model {key!r} in this config (models: {', '.join(m.model_key for m in self.models)})")


# ---------------------------------------------------------------------------- validation


def validate(cfg: Config) -> Config:
    """Check every range; raise ConfigError naming the first bad field. Returns ``cfg``."""
    d, t = cfg.data, cfg.train
    checks = [
        ("data.label", d.label in LABELS, f"must be one of {', '.join(LABELS)}"),
        ("data.train_steps", d.train_steps >= 1, "must be >= 1"),
        ("data.val_steps", d.val_steps >= 1, "must be >= 1"),
        ("data.max_path_length", d.max_path_length > 0, "must be > 0"),
        ("train.seq_len", t.seq_len >= 1, "must be >= 1"),
        ("train.batch_size", t.batch_size >= 1, "must be >= 1"),
        ("train.epochs", t.epochs >= 1, "must be >= 1"),
        ("train.optimizer", t.optimizer in OPTIMIZERS, f"must be one of {', '.join(OPTIMIZERS)}"),
        ("train.learning_rate", t.learning_rate > 0 and math.isfinite(t.learning_rate), "must be > 0"),
        ("train.rho", 0 < t.rho < 1, "must be in (0, 1)"),
        ("train.adadelta_eps", t.adadelta_eps > 0 and math.isfinite(t.adadelta_eps), "must be > 0"),
        ("train.schedule", t.schedule in SCHEDULES, f"must be one of {', '.join(SCHEDULES)}"),
        ("train.l1", t.l1 >= 0 and math.isfinite(t.l1), "must be >= 0"),
        ("train.checkpoint_every", t.checkpoint_every >= 1, "must be >= 1"),
        ("train.keep_checkpoints", t.keep_checkpoints >= 1, "must be >= 1"),
        ("train.target_accuracy", 0 <= t.target_accuracy <= 1, "must be in [0, 1]"),
        ("train.loss", t.loss in LOSSES, f"must be one of {', '.join(LOSSES)}"),
        ("dagger.rounds", cfg.dagger.rounds >= 0, "must be >= 0"),
        ("dagger.problems", cfg.dagger.problems >= 1, "must be >= 1"),
        ("dagger.beta", 0 <= cfg.dagger.beta <= 1, "must be in [0, 1]"),
        ("dagger.beta_decay", 0 <= cfg.dagger.beta_decay <= 1, "must be in [0, 1]"),
        ("dagger.teacher", cfg.dagger.teacher in DAGGER_TEACHERS, f"must be one of {', '.join(DAGGER_TEACHERS)}"),
        ("dagger.mixing", cfg.dagger.mixing in DAGGER_MIXINGS, f"must be one of {', '.join(DAGGER_MIXINGS)}"),
        ("dagger.mixing", cfg.dagger.mixing == "problem" or cfg.dagger.teacher == "window",
         "step mixing needs the device teacher (dagger.teacher: window); the host teachers label whole walks"),
        ("dagger.epochs", cfg.dagger.epochs >= 1, "must be >= 1"),
        ("dagger.learning_rate", cfg.dagger.learning_rate > 0 and math.isfinite(cfg.dagger.learning_rate),
         "must be > 0"),
        ("dagger.max_steps", cfg.dagger.max_steps >= 0, "must be >= 0"),
        ("dagger.seed", cfg.dagger.seed >= 0, "must be >= 0"),
    ]
    for key, ok, rule in checks:
        if not ok:
            raise ConfigError(f"{key} = {_get(cfg, key)!r}: {rule}")
    if cfg.dagger.teacher == "window":
        try:
            cfg.dagger.window.validate()
        except ConfigError as err:
            raise ConfigError(f"dagger.{err}") from None
    if d.mix is not None:
        from jaxnav.errors import JaxnavError
        from jaxnav.maps.mixture import mixture_specs

        if d.maps is not None:
            raise ConfigError(f"data.mix = {d.mix!r}: set data.maps or data.mix, not both")
        try:
            mixture_specs(d.mix, d.mix_size)
        except JaxnavError as err:
            raise ConfigError(f"data.mix: {err}") from None
    if not cfg.models:
        raise ConfigError("models: the list of models is empty")
    seen = set()
    for i, m in enumerate(cfg.models):
        try:
            m.validate()
        except ValueError as err:
            raise ConfigError(f"models.{i}: {err}") from None
        if m.model_key in seen:
            raise ConfigError(f"models.{i}: two models named {m.model_key!r} (set a distinct name)")
        seen.add(m.model_key)
    return cfg


def _get(cfg: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        cfg = getattr(cfg, part)
    return cfg


# ---------------------------------------------------------------------------- loading


def from_dict(data: dict, base: Config | None = None) -> Config:
    """A validated Config from a nested mapping over ``base`` (default: the defaults)."""
    return validate(presets.build(Config, data if data is not None else {}, "", base))


def load_yaml(path: str | Path, base: Config | None = None) -> Config:
    """Read a preset (a path or a preset name; its ``base:`` chain merged) or a run's ``config.yaml``;
    ConfigError naming the file on any problem."""
    return presets.load(Config, validate, path, base=base)


def apply_set(cfg: Config, assignment: str) -> Config:
    """``cfg`` with one ``dotted.key=value`` override applied (validated).

    Keys: ``train.epochs``, ``data.label``, ``name``; ``models=lstm,mlp`` (kinds with default
    settings); ``models.0.hidden`` or ``models.lstm.hidden`` (by position or by name).
    """
    return validate(presets.apply_set(cfg, assignment))


def resolve(config_path: str | Path | None = None, sets: list[str] | tuple[str, ...] = (),
            base: Config | None = None) -> Config:
    """The preset at ``config_path`` over the defaults (else ``base``, else the defaults), then each ``--set``."""
    return presets.load(Config, validate, config_path, sets, base=None if config_path is not None else base)


# ---------------------------------------------------------------------------- the field's cost map (field-fit)


@dataclasses.dataclass(frozen=True)
class FitConfig:
    """Fitting the field's learned cost map by evolution strategies (``algo: field-fit``,
    :mod:`jaxnav.training.fit`)."""

    algo: str = "field-fit"
    name: str = "field-fit"
    data: DataConfig = DataConfig()  # the training maps (data.maps / data.mix; data.max_path_length); no datasets
    window: WindowConfig = WindowConfig(size=64, sweeps=4)  # the planner's window (its unknown_cost: the start)
    seed: int = 0  # problem draws and search directions
    generations: int = 12  # one gradient step each
    pairs: int = 8  # antithetic search directions per generation (2 pairs + 1 rollouts)
    sigma: float = 0.1  # the search directions' scale
    learning_rate: float = 0.05  # Adam's rate on the weights
    problems: int = 512  # training problems per generation (the same for every candidate)
    budgets: tuple[float, ...] = (1.25, 1.5, 1.75, 2.0)  # the fitness: mean share solved within these x A* steps
    keep_checkpoints: int = 3
    max_seconds: float | None = None  # stop after the first generation past this wall time


def _check_map_run(cfg, checks: list):
    """``checks`` (``(key, ok, rule)``) and the ones every run on the training maps without datasets shares
    (field-fit, occupancy: checkpoints kept, the time limit, the path length, the maps folder); ConfigError naming
    the first bad key. Returns ``cfg``."""
    checks = checks + [("keep_checkpoints", cfg.keep_checkpoints >= 1, "must be >= 1"),
                       ("max_seconds", cfg.max_seconds is None or cfg.max_seconds >= 0, "must be >= 0"),
                       ("data.max_path_length", cfg.data.max_path_length > 0, "must be > 0")]
    for key, ok, rule in checks:
        if not ok:
            raise ConfigError(f"{key} = {_get(cfg, key)!r}: {rule}")
    if cfg.data.maps is not None and not Path(cfg.data.maps).is_dir():
        raise ConfigError(f"data.maps = {cfg.data.maps!r}: no such maps folder")
    return cfg


def validate_fit(cfg: FitConfig) -> FitConfig:
    """Check a field-fit config; ConfigError naming the first bad field. Returns ``cfg``."""
    if cfg.algo != "field-fit":
        raise ConfigError(f"algo = {cfg.algo!r}: this command runs algo: field-fit")
    cfg.window.validate()
    checks = [("generations", cfg.generations >= 1, "must be >= 1"),
              ("pairs", cfg.pairs >= 1, "must be >= 1"),
              ("sigma", math.isfinite(cfg.sigma) and cfg.sigma > 0, "must be > 0"),
              ("learning_rate", math.isfinite(cfg.learning_rate) and cfg.learning_rate > 0, "must be > 0"),
              ("problems", cfg.problems >= 1, "must be >= 1"),
              ("budgets", len(cfg.budgets) >= 1 and all(math.isfinite(b) and b > 0 for b in cfg.budgets),
               "must be one or more positive factors")]
    return _check_map_run(cfg, checks)


def resolve_fit(source: str | Path | dict | None = None, sets: list[str] | tuple[str, ...] = (),
                base: FitConfig | None = None) -> FitConfig:
    """The field-fit preset ``source`` (path, name or mapping) over ``base`` (else the defaults), then each
    ``--set``."""
    return presets.load(FitConfig, validate_fit, source, sets, base=base)


# ---------------------------------------------------------------------------- occupancy anticipation


@dataclasses.dataclass(frozen=True)
class OccupancyRunConfig:
    """Training the occupancy network by supervised learning (``algo: occupancy``,
    :mod:`jaxnav.training.occupancy`)."""

    algo: str = "occupancy"
    name: str = "occupancy"
    data: DataConfig = DataConfig()  # the training maps (data.maps / data.mix; data.max_path_length); no datasets
    window: WindowConfig = WindowConfig(size=32, sweeps=4)  # the planner whose walks leave the windows
    occupancy: OccupancyConfig = OccupancyConfig()  # the network
    seed: int = 0  # problem draws, sampled steps, initial weights, minibatches
    problems: int = 1024  # walks of the free-space planner on the training maps (strict, 2x the A* steps)
    samples_per_walk: int = 4  # windows kept from each walk, at uniformly drawn steps
    val_fraction: float = 0.2  # this share of the training maps (the last by name) gives the validation windows
    updates: int = 1500  # Adam steps
    batch: int = 32  # windows a step
    learning_rate: float = 3e-3
    log_every: int = 250  # updates per progress unit (a metrics line and a checkpoint)
    prices: tuple[float, ...] = (0.5, 1.0, 2.0)  # the evaluation's planner: unknown cells cost 1 + price * p
    keep_checkpoints: int = 3
    max_seconds: float | None = None  # stop after the first unit past this wall time


def validate_occupancy(cfg: OccupancyRunConfig) -> OccupancyRunConfig:
    """Check an occupancy config; ConfigError naming the first bad field. Returns ``cfg``."""
    if cfg.algo != "occupancy":
        raise ConfigError(f"algo = {cfg.algo!r}: this command runs algo: occupancy")
    cfg.window.validate()
    cfg.occupancy.validate()
    checks = [("problems", cfg.problems >= 2, "must be >= 2"),
              ("samples_per_walk", 1 <= cfg.samples_per_walk <= 64, "must be in 1..64"),
              ("val_fraction", math.isfinite(cfg.val_fraction) and 0 < cfg.val_fraction < 1, "must be in (0, 1)"),
              ("updates", cfg.updates >= 1, "must be >= 1"),
              ("batch", cfg.batch >= 1, "must be >= 1"),
              ("learning_rate", math.isfinite(cfg.learning_rate) and cfg.learning_rate > 0, "must be > 0"),
              ("log_every", cfg.log_every >= 1, "must be >= 1"),
              ("prices", len(cfg.prices) <= 8 and all(math.isfinite(x) and 0 < x <= 3 for x in cfg.prices),
               "must be up to 8 prices in (0, 3]")]
    return _check_map_run(cfg, checks)


def resolve_occupancy(source: str | Path | dict | None = None, sets: list[str] | tuple[str, ...] = (),
                      base: OccupancyRunConfig | None = None) -> OccupancyRunConfig:
    """The occupancy preset ``source`` (path, name or mapping) over ``base`` (else the defaults), then each
    ``--set``."""
    return presets.load(OccupancyRunConfig, validate_occupancy, source, sets, base=base)


# ---------------------------------------------------------------------------- PPO


@dataclasses.dataclass(frozen=True)
class PPODataConfig:
    """The PPO problem pool (:func:`jaxnav.sim.gymnax_env.build_params`)."""

    goals_per_map: int = 8
    starts_per_goal: int = 512
    min_length: float = 1.0
    max_length: float = 300.0
    field_dtype: str = "float32"
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """A recurrent PPO run (``algo: ppo``) from a supervised start (:mod:`jaxnav.training.ppo_adapter`)."""

    algo: str = "ppo"
    name: str = "ppo"
    supervised: str = "configs/paper-lstm.yaml"  # the supervised preset (path or name) trained into RUN/supervised
    init: str | None = None  # a supervised run folder to start from instead; 'scratch': fresh parameters of `model`
    init_model: str | None = None  # which model of that run (default: its first recurrent one)
    model: ModelConfig = ModelConfig(kind="lstm")  # the model from scratch
    maps: str | None = None  # a Moving AI folder whose training split is used (None: the start's own maps)
    protocol: str = "strict"  # strict | paper (masked moves)
    seed: int = 0
    chunk_updates: int = 10  # updates per jitted chunk: the checkpoint and log period
    keep_checkpoints: int = 3
    max_seconds: float | None = None  # stop (and write the run folder) after the first chunk past this wall time
    data: PPODataConfig = PPODataConfig()
    ppo: PPOSettings = PPOSettings()


PROTOCOLS = ("strict", "paper")


def validate_ppo(cfg: PPOConfig) -> PPOConfig:
    """Check a PPO config; ConfigError naming the first bad field. Returns ``cfg``."""
    if cfg.algo != "ppo":
        raise ConfigError(f"algo = {cfg.algo!r}: this command runs algo: ppo")
    cfg.ppo.validate()
    try:
        cfg.model.validate()
    except ValueError as err:
        raise ConfigError(f"model: {err}") from None
    if cfg.model.kind == "mlp":
        raise ConfigError("model.kind = 'mlp': PPO here trains the recurrent agents (an LSTM kind)")
    if cfg.protocol not in PROTOCOLS:
        raise ConfigError(f"protocol = {cfg.protocol!r}: expected strict or paper")
    checks = [("chunk_updates", cfg.chunk_updates >= 1, "must be >= 1"),
              ("keep_checkpoints", cfg.keep_checkpoints >= 1, "must be >= 1"),
              ("max_seconds", cfg.max_seconds is None or cfg.max_seconds >= 0, "must be >= 0"),
              ("data.goals_per_map", cfg.data.goals_per_map >= 1, "must be >= 1"),
              ("data.starts_per_goal", cfg.data.starts_per_goal >= 1, "must be >= 1")]
    for key, ok, rule in checks:
        if not ok:
            raise ConfigError(f"{key} = {_get(cfg, key)!r}: {rule}")
    return cfg


def resolve_ppo(source: str | Path | dict | None = None, sets: list[str] | tuple[str, ...] = (),
                base: PPOConfig | None = None) -> PPOConfig:
    """The PPO preset ``source`` (path, name or mapping) over ``base`` (else the defaults), then each ``--set``."""
    return presets.load(PPOConfig, validate_ppo, source, sets, base=base)
