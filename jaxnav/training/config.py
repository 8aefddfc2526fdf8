"""The typed configuration of a training run: dataclasses, YAML presets, ``--set`` overrides.

Read at the entry point only (``python -m jaxnav.train``); everything below it takes plain
values. A preset YAML holds only the fields it changes; the rest keep the defaults here.
Every bad key, type or value raises :class:`~jaxnav.errors.ConfigError` naming it.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from jaxnav.agents.models import MODEL_KINDS, ModelConfig
from jaxnav.data.streams import LABELS
from jaxnav.errors import ConfigError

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


DAGGER_TEACHERS = ("field", "dstar-lite", "replan-astar")  # jaxnav.planning.teacher.TEACHERS


@dataclasses.dataclass(frozen=True)
class DaggerConfig:
    """DAgger rounds after the supervised epochs (:mod:`jaxnav.training.dagger`); ``rounds: 0`` = none."""

    rounds: int = 0  # DAgger rounds after the supervised epochs (0: plain supervised training)
    problems: int = 2000  # training-map problems rolled out per round
    beta: float = 0.5  # round 1's teacher probability: a problem is executed by the teacher with probability beta
    beta_decay: float = 0.5  # beta of round i (1-based) = beta * beta_decay ** (i - 1)
    teacher: str = "dstar-lite"  # field (full map) | dstar-lite | replan-astar (on the agent's own knowledge map)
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
        ("dagger.epochs", cfg.dagger.epochs >= 1, "must be >= 1"),
        ("dagger.learning_rate", cfg.dagger.learning_rate > 0 and math.isfinite(cfg.dagger.learning_rate),
         "must be > 0"),
        ("dagger.max_steps", cfg.dagger.max_steps >= 0, "must be >= 0"),
        ("dagger.seed", cfg.dagger.seed >= 0, "must be >= 0"),
    ]
    for key, ok, rule in checks:
        if not ok:
            raise ConfigError(f"{key} = {_get(cfg, key)!r}: {rule}")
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


# ---------------------------------------------------------------------------- dict <-> dataclass


def to_dict(cfg: Config) -> dict:
    """Plain dict (lists, not tuples) of ``cfg``, as written to ``config.yaml``."""

    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        return v

    return plain(cfg)


def to_yaml(cfg: Config) -> str:
    """The YAML text of ``cfg``."""
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)


def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """``value`` (from YAML) checked against type ``tp``; ConfigError naming ``where``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(tp)
        if value is None and type(None) in options:
            return None
        inner = [o for o in options if o is not type(None)]
        return _coerce(value, inner[0], where)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{where} = {value!r}: expected true or false")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(f"{where} = {value!r}: expected an integer")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                pass
        raise ConfigError(f"{where} = {value!r}: expected a number")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{where} = {value!r}: expected a string")
    if origin is tuple:
        (item,) = typing.get_args(tp)[:1]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} = {value!r}: expected a list")
        return tuple(_coerce(v, item, f"{where}.{i}") for i, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        return _from_dict(tp, value, where)
    raise ConfigError(f"{where}: unsupported field type {tp}")  # pragma: no cover


def _from_dict(cls, data: Any, where: str, base=None):
    """A ``cls`` from a mapping, starting from ``base`` (default ``cls()``)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'config'}: expected a mapping, got {data!r}")
    hints = _hints(cls)
    base = base if base is not None else cls()
    changes = {}
    for key, value in data.items():
        path = f"{where}.{key}" if where else str(key)
        if key not in hints:
            raise ConfigError(f"unknown config key {path!r} (known: {', '.join(hints)})")
        if cls is Config and key == "models":
            changes[key] = _models_from(value, path)
        else:
            sub_base = getattr(base, key)
            if dataclasses.is_dataclass(hints[key]):
                changes[key] = _from_dict(hints[key], value, path, sub_base)
            else:
                changes[key] = _coerce(value, hints[key], path)
    return dataclasses.replace(base, **changes)


def _models_from(value: Any, where: str) -> tuple[ModelConfig, ...]:
    """A models list: each entry a kind name or a mapping of ModelConfig fields."""
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{where} = {value!r}: expected a list of models")
    out = []
    for i, item in enumerate(value):
        if isinstance(item, str):
            item = {"kind": item}
        out.append(_from_dict(ModelConfig, item, f"{where}.{i}"))
    return tuple(out)


def from_dict(data: dict, base: Config | None = None) -> Config:
    """A validated Config from a nested mapping over ``base`` (default: the defaults)."""
    return validate(_from_dict(Config, data if data is not None else {}, "", base))


def load_yaml(path: str | Path, base: Config | None = None) -> Config:
    """Read a preset or a run's ``config.yaml``; ConfigError naming the file on any problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: cannot read config: {err}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or "invalid YAML"
        raise ConfigError(f"{path}{line}: unreadable YAML: {problem}") from None
    try:
        return from_dict(data if data is not None else {}, base)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


# ---------------------------------------------------------------------------- --set key=value


def _parse_text(text: str, tp: Any, where: str) -> Any:
    """A command-line string parsed by the field type ``tp``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        if text.strip().lower() in ("none", "null", ""):
            return None
        inner = [o for o in typing.get_args(tp) if o is not type(None)]
        return _parse_text(text, inner[0], where)
    if tp is bool:
        low = text.strip().lower()
        if low in ("true", "yes", "on", "1"):
            return True
        if low in ("false", "no", "off", "0"):
            return False
        raise ConfigError(f"{where} = {text!r}: expected true or false")
    if tp is int:
        try:
            return int(text)
        except ValueError:
            raise ConfigError(f"{where} = {text!r}: expected an integer") from None
    if tp is float:
        try:
            return float(text)
        except ValueError:
            raise ConfigError(f"{where} = {text!r}: expected a number") from None
    if tp is str:
        return text
    if origin is tuple:
        item = typing.get_args(tp)[0]
        body = text.strip().strip("[]()")
        parts = [p.strip() for p in body.split(",") if p.strip()]
        return tuple(_parse_text(p, item, f"{where}.{i}") for i, p in enumerate(parts))
    raise ConfigError(f"{where}: cannot be set from the command line")  # pragma: no cover


def apply_set(cfg: Config, assignment: str) -> Config:
    """``cfg`` with one ``dotted.key=value`` override applied (validated).

    Keys: ``train.epochs``, ``data.label``, ``name``; ``models=lstm,mlp`` (kinds with default
    settings); ``models.0.hidden`` or ``models.lstm.hidden`` (by position or by name).
    """
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment!r}: expected key=value")
    key, text = (s.strip() for s in assignment.split("=", 1))
    parts = key.split(".")
    if not all(parts):
        raise ConfigError(f"--set {assignment!r}: bad key {key!r}")
    if parts[0] == "models":
        return validate(_set_models(cfg, parts[1:], text, key))
    if parts[0] not in _hints(Config):
        raise ConfigError(f"unknown config key {key!r} (known: {', '.join(_hints(Config))})")
    return validate(_set_in(cfg, parts, text, key))


def _set_in(obj: Any, parts: list[str], text: str, full: str) -> Any:
    hints = _hints(type(obj))
    head = parts[0]
    if head not in hints:
        prefix = full[: len(full) - len(".".join(parts))].rstrip(".")
        where = f" in {prefix}" if prefix else ""
        raise ConfigError(f"unknown config key {full!r}: no field {head!r}{where} (known: {', '.join(hints)})")
    tp = hints[head]
    if dataclasses.is_dataclass(tp):
        if len(parts) == 1:
            raise ConfigError(f"{full!r} is a section; set one of its fields ({', '.join(_hints(tp))})")
        return dataclasses.replace(obj, **{head: _set_in(getattr(obj, head), parts[1:], text, full)})
    if len(parts) > 1:
        raise ConfigError(f"unknown config key {full!r}: {head!r} has no fields")
    return dataclasses.replace(obj, **{head: _parse_text(text, tp, full)})


def _set_models(cfg: Config, parts: list[str], text: str, full: str) -> Config:
    if not parts:
        kinds = [k.strip() for k in text.split(",") if k.strip()]
        for k in kinds:
            if k not in MODEL_KINDS:
                raise ConfigError(f"models = {text!r}: {k!r} is not one of {', '.join(MODEL_KINDS)}")
        return dataclasses.replace(cfg, models=tuple(ModelConfig(kind=k) for k in kinds))
    selector, rest = parts[0], parts[1:]
    keys = [m.model_key for m in cfg.models]
    if selector.isdigit():
        index = int(selector)
        if index >= len(cfg.models):
            raise ConfigError(f"{full!r}: there are only {len(cfg.models)} models")
    elif selector in keys:
        index = keys.index(selector)
    else:
        raise ConfigError(f"{full!r}: no model {selector!r} (models: {', '.join(keys)})")
    if not rest:
        raise ConfigError(f"{full!r}: name a model field, e.g. models.{selector}.hidden")
    models = list(cfg.models)
    models[index] = _set_in(models[index], rest, text, full)
    return dataclasses.replace(cfg, models=tuple(models))


def resolve(config_path: str | Path | None = None, sets: list[str] | tuple[str, ...] = (),
            base: Config | None = None) -> Config:
    """The preset at ``config_path`` over the defaults (else ``base``, else the defaults), then each ``--set``."""
    if config_path is not None:
        cfg = load_yaml(config_path)
    else:
        cfg = validate(base if base is not None else Config())
    for s in sets:
        cfg = apply_set(cfg, s)
    return cfg


def differences(a: Config, b: Config, ignore: tuple[str, ...] = ()) -> list[tuple[str, Any, Any]]:
    """``[(dotted key, value in a, value in b)]`` where the two configs differ (``ignore`` skipped)."""
    out: list[tuple[str, Any, Any]] = []

    def walk(x, y, prefix):
        if prefix in ignore:
            return
        if isinstance(x, dict) and isinstance(y, dict):
            for k in dict.fromkeys([*x, *y]):
                walk(x.get(k), y.get(k), f"{prefix}.{k}" if prefix else str(k))
        elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
            for i, (u, v) in enumerate(zip(x, y)):
                walk(u, v, f"{prefix}.{i}")
        elif x != y:
            out.append((prefix, x, y))

    walk(to_dict(a), to_dict(b), "")
    return out
