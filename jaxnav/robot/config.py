"""The robot task's typed config: nested frozen dataclasses read from YAML at the entry point only.

A preset names ``task: robot`` at the top (the discriminator ``python -m jaxnav.train`` and
``python -m jaxnav.evaluate`` read from the parsed config); ``--set key.sub=value`` overrides a field. Files,
``base:``, ``--set`` and errors go through the one loader, :mod:`jaxnav.training.presets`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from jaxnav.errors import ConfigError
from jaxnav.robot.traces import HIDDEN_AIMS, LabelSettings, TeacherSettings
from jaxnav.training import presets


@dataclasses.dataclass(frozen=True)
class MapConfig:
    """The world: a seeded office floor, or a Moving AI map with a cell size."""

    kind: str = "office"  # office | movingai
    seed: int = 0
    width_m: float = 10.0
    height_m: float = 7.0
    resolution: float = 0.05  # m per cell
    rooms_per_side: int = 0  # 0: one open lab (the paper's set-up); >= 1: rooms on both sides of a corridor
    furniture_per_room: int = 6
    path: str | None = None  # movingai: the .map file


@dataclasses.dataclass(frozen=True)
class ScannerConfig:
    """Scanner options (720 beams over [-90, +90) deg are fixed by the features)."""

    max_range: float = 30.0
    noise_std: float = 0.0
    dropout: float = 0.0


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """Dataset sizes and seeds (Table VII: 3,000 training and 1,000 validation samples)."""

    train_samples: int = 3000
    val_samples: int = 1000
    train_seed: int = 1
    val_seed: int = 2
    cache_dir: str | None = None


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """The LSTM (Figure 6: one LSTM layer, a dense layer to the 5 classes) and its input scaling."""

    hidden: int = 12
    range_cap: float = 30.0  # m: sections scaled log1p(min(r, cap)) / log1p(cap)
    distance_cap: float = 20.0  # m: distance scaled the same way
    angle_gain: float = 1.0  # the goal angle and heading enter the LSTM as angle_gain x angle / pi
    goal_section: bool = False  # a 13th input computed from the 12: log(range towards the goal / goal distance)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings."""

    seq_len: int = 30
    batch_size: int = 16
    epochs: int = 150
    optimizer: str = "adam"  # adam | adadelta
    learning_rate: float = 0.01
    rho: float = 0.95  # adadelta's decay (the paper's "momentum")
    l1: float = 0.0
    schedule: str = "constant"  # constant | cosine (learning rate decayed to 0 over the epochs)
    weight_decay: float = 0.0  # adam only: decoupled weight decay (AdamW) on the weight matrices
    augment: str = "none"  # none | mirror: add every training trace reflected left-right (see train.mirror)
    label_smoothing: float = 0.0  # > 0: the loss's targets mix this much of the uniform distribution
    input_noise: float = 0.0  # > 0: training inputs' sections and goal distance scaled by exp(this x N(0, 1))
    windows: int = 1  # > 1: the training stream also cut into sequences shifted by seq_len / windows steps
    heading_jitter: bool = False  # true: every training sequence's absolute heading turned by a random angle
    ensemble: int = 1  # > 1: this many networks (seeds) trained side by side, their logits averaged
    keep: str = "best"  # best: the parameters of the best validation epoch (early stopping); final: the last


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """Online tests in the continuous simulator."""

    seed: int = 3
    bins: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0)  # straight start-goal distance edges (m)
    problems_per_bin: int = 40
    success_radius: float = 0.5  # m
    budget_factor: float = 3.0  # step budget: factor * A* length / step length + min_budget
    min_budget: int = 20
    fixed_budget: int = 0  # > 0: this budget for every problem instead (the authors had no limit)
    turn_sign: float = 1.0  # -1: the authors' deployment inverted the trained turn direction
    pictures: int = 4


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """Everything one robot run needs."""

    task: str = "robot"
    name: str = "robot"
    seed: int = 0
    map: MapConfig = MapConfig()
    scanner: ScannerConfig = ScannerConfig()
    teacher: TeacherSettings = dataclasses.field(default_factory=TeacherSettings)
    labels: LabelSettings = dataclasses.field(default_factory=LabelSettings)
    data: DataConfig = DataConfig()
    model: ModelConfig = ModelConfig()
    train: TrainConfig = TrainConfig()
    eval: EvalConfig = EvalConfig()


def validate(cfg: RobotConfig) -> RobotConfig:
    """``cfg`` if its values make sense, else ConfigError naming the first bad one."""
    checks = [
        (cfg.task == "robot", "task must be 'robot'"),
        (cfg.map.kind in ("office", "movingai"), f"map.kind = {cfg.map.kind!r}: expected office or movingai"),
        (cfg.map.kind != "movingai" or cfg.map.path, "map.path: a movingai map needs a .map file"),
        (cfg.map.resolution > 0, f"map.resolution = {cfg.map.resolution}: must be > 0"),
        (cfg.labels.goal_angle in ("relative", "world"), f"labels.goal_angle = {cfg.labels.goal_angle!r}"),
        (cfg.labels.lag >= 0, f"labels.lag = {cfg.labels.lag}: must be >= 0"),
        (cfg.data.train_samples >= 1 and cfg.data.val_samples >= 1, "data.*_samples must be >= 1"),
        (cfg.train.seq_len >= 1 and cfg.train.batch_size >= 1 and cfg.train.epochs >= 1,
         "train.seq_len, batch_size and epochs must be >= 1"),
        (cfg.train.optimizer in ("adam", "adadelta"), f"train.optimizer = {cfg.train.optimizer!r}: adam or adadelta"),
        (cfg.train.schedule in ("constant", "cosine"), f"train.schedule = {cfg.train.schedule!r}: constant or cosine"),
        (cfg.train.weight_decay >= 0, f"train.weight_decay = {cfg.train.weight_decay}: must be >= 0"),
        (cfg.train.augment in ("none", "mirror"), f"train.augment = {cfg.train.augment!r}: none or mirror"),
        (0 <= cfg.train.label_smoothing < 1, f"train.label_smoothing = {cfg.train.label_smoothing}: must be in [0, 1)"),
        (cfg.train.input_noise >= 0, f"train.input_noise = {cfg.train.input_noise}: must be >= 0"),
        (1 <= cfg.train.windows <= cfg.train.seq_len,
         f"train.windows = {cfg.train.windows}: must be in 1..train.seq_len ({cfg.train.seq_len})"),
        (cfg.train.ensemble >= 1, f"train.ensemble = {cfg.train.ensemble}: must be >= 1"),
        (cfg.train.keep in ("best", "final"), f"train.keep = {cfg.train.keep!r}: best or final"),
        (cfg.model.angle_gain > 0, f"model.angle_gain = {cfg.model.angle_gain}: must be > 0"),
        (cfg.model.hidden >= 1, f"model.hidden = {cfg.model.hidden}: must be >= 1"),
        (cfg.eval.turn_sign in (1.0, -1.0), f"eval.turn_sign = {cfg.eval.turn_sign}: must be 1 or -1"),
        (len(cfg.eval.bins) >= 2 and list(cfg.eval.bins) == sorted(cfg.eval.bins), "eval.bins: >= 2 increasing edges"),
        (cfg.teacher.hidden_aim in HIDDEN_AIMS,
         f"teacher.hidden_aim = {cfg.teacher.hidden_aim!r}: one of {', '.join(HIDDEN_AIMS)}"),
        (cfg.teacher.no_reversal >= 0, f"teacher.no_reversal = {cfg.teacher.no_reversal}: must be >= 0"),
        (cfg.teacher.hidden_band >= 0, f"teacher.hidden_band = {cfg.teacher.hidden_band}: must be >= 0"),
        (cfg.teacher.tangent_clear > 0, f"teacher.tangent_clear = {cfg.teacher.tangent_clear}: must be > 0"),
        (cfg.teacher.radius > 0, f"teacher.radius = {cfg.teacher.radius}: must be > 0"),
    ]
    for ok, message in checks:
        if not ok:
            raise ConfigError(message)
    return cfg


def from_dict(data: dict, base: RobotConfig | None = None) -> RobotConfig:
    """A validated config from a (YAML) dict over ``base`` (the defaults)."""
    return validate(presets.build(RobotConfig, data, "", base))


def is_robot_config(path: str | Path) -> bool:
    """True where the YAML file at ``path`` (its ``base:`` chain merged) has ``task: robot`` (False if unreadable)."""
    try:
        return presets.kind_of(presets.read_preset(path)[0]) == "robot"
    except ConfigError:
        return False


def load(path: str | Path | dict | None, sets: list[str] | tuple[str, ...] = ()) -> RobotConfig:
    """The config of a preset (path, name or mapping; ``base:`` merged) plus ``--set`` overrides; ConfigError
    naming the file or key (:func:`jaxnav.training.presets.load`)."""
    return presets.load(RobotConfig, validate, path, sets)


def to_dict(cfg: RobotConfig) -> dict:
    """A YAML-ready dict (tuples as lists)."""
    return presets.to_dict(cfg)


def to_yaml(cfg: RobotConfig) -> str:
    """The config as YAML text (reads back with :func:`from_dict`)."""
    return presets.to_yaml(cfg)
