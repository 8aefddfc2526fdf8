"""The one config loader: preset files and names, ``base:`` chains, typed dataclasses, ``--set`` overrides.

Every command's config (supervised and DAgger :class:`jaxnav.training.config.Config`, PPO
:class:`jaxnav.training.config.PPOConfig`, the robot's :class:`jaxnav.robot.config.RobotConfig`) is a tree of
frozen dataclasses read through these functions, so a preset file, a ``--set`` and an error look the same
everywhere:

- :func:`find_preset` turns ``--config`` text into a file: an existing path, else a preset NAME (``best``,
  ``ppo``, ``robot-large``) found anywhere under ``configs/``; an old path ``configs/NAME.yaml`` whose file
  moved into a folder resolves to the preset of that name; the presets folder is :func:`presets_dir`, the
  package data ``jaxnav.configs`` (the repository's ``configs/``, installed inside the package by a wheel);
- :func:`read_preset` reads the YAML mapping, and when it says ``base: OTHER`` (a path relative to the
  preset's own folder, or a preset name) merges it over OTHER's mapping, recursively (mappings merge key by
  key, anything else, lists included, replaces); chains are allowed, a cycle is a one-line error;
- :func:`build` makes the typed dataclass from a mapping over a base instance (unknown key, wrong type:
  ConfigError naming the dotted key), :func:`apply_set` one ``dotted.key=value`` override;
- :func:`kind_of` reads the discriminator of a mapping: ``task: robot``, ``algo: ppo``, else supervised.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.resources
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from jaxnav.errors import ConfigError

PRESETS_PACKAGE = "jaxnav.configs"  # the presets: pyproject maps this package onto the repository's configs/
KINDS = ("supervised", "ppo", "field-fit", "occupancy", "robot")  # what a config trains (the discriminator's values)

# ---------------------------------------------------------------------------- preset files and names


def _package_data_dir() -> Path | None:
    """Where the installed package data :data:`PRESETS_PACKAGE` is (None: not installed).

    A wheel installs it as ``site-packages/jaxnav/configs``; an editable install (``pip install -e .``) maps
    it onto the clone's ``configs/`` itself. Installed packages are folders (pip unpacks wheels), so the
    resource is a real path.
    """
    try:
        return Path(str(importlib.resources.files(PRESETS_PACKAGE))).resolve()
    except ModuleNotFoundError:
        return None


@functools.cache
def presets_dir() -> Path:
    """The folder of the presets: the package data :data:`PRESETS_PACKAGE`, the same lookup for a wheel and a clone.

    It must belong to the ``jaxnav`` running this code: inside it (a wheel) or beside it (a clone). When it
    does not (this ``jaxnav`` is a source tree on ``sys.path`` that is not the installed one, e.g. a second
    git worktree sharing a virtualenv, or a checkout never installed), the presets are that tree's own
    ``configs/``, never another tree's.
    """
    package = Path(__file__).resolve().parents[1]
    found = _package_data_dir()
    if found in (package / "configs", package.parent / "configs"):
        return found
    return package.parent / "configs"


def preset_files(root: Path | None = None) -> dict[str, Path]:
    """Preset name -> file, for every ``*.yaml`` under ``root`` (default :func:`presets_dir`, any folder);
    ConfigError on a name used twice."""
    found: dict[str, Path] = {}
    for path in sorted(Path(root if root is not None else presets_dir()).rglob("*.yaml")):
        name = path.name.removesuffix(".yaml")
        if name in found:
            raise ConfigError(f"{path}: preset name {name!r} is also {found[name]} (names must be unique)")
        found[name] = path
    return found


def _looks_like_preset(path: Path) -> bool:
    """Whether a missing path may name a preset: a bare name, a file directly in a ``configs`` folder, a relative
    ``configs/...`` path (the repository's layout, also outside a clone) or a path under :func:`presets_dir`."""
    return (len(path.parts) == 1 or path.parent.name == "configs" or path.parts[:1] == ("configs",)
            or presets_dir() in path.resolve().parents)


def find_preset(text: str | Path, relative_to: Path | None = None) -> Path:
    """The preset file of ``--config`` text (or a ``base:`` value, first tried relative to ``relative_to``)."""
    path = Path(text)
    if relative_to is not None and not path.is_absolute() and (relative_to / path).is_file():
        return relative_to / path
    if path.is_file():
        return path
    if _looks_like_preset(path):
        named = preset_files().get(path.name.removesuffix(".yaml"))
        if named is not None:
            return named
    raise ConfigError(f"{text}: no such config file")


def read_mapping(path: Path) -> dict:
    """The YAML mapping in ``path`` (empty file: ``{}``); ConfigError naming the file (and line) on any problem."""
    try:
        text = Path(path).read_text(encoding="utf-8")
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
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: config: expected a mapping, got {data!r}")
    return data


def merge(base: dict, over: dict) -> dict:
    """``over`` laid on ``base``: mappings merge key by key, any other value (a list too) replaces."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def read_preset(source: str | Path, _chain: tuple[Path, ...] = ()) -> tuple[dict, Path]:
    """``(mapping, file)`` of a preset path or name, its ``base:`` chain merged in (the ``base`` key removed)."""
    path = find_preset(source) if not _chain else Path(source)
    data = read_mapping(path)
    base = data.pop("base", None)
    if base is None:
        return data, path
    if not isinstance(base, str) or not base.strip():
        raise ConfigError(f"{path}: base = {base!r}: expected a preset file or name")
    try:
        base_path = find_preset(base, relative_to=path.parent)
    except ConfigError:
        raise ConfigError(f"{path}: base = {base!r}: no such preset (a path from {path.parent}, or a name)") from None
    chain = (*_chain, path.resolve())
    if base_path.resolve() in chain:
        names = " -> ".join(p.name for p in (*chain, base_path.resolve()))
        raise ConfigError(f"{path}: base = {base!r} makes a cycle ({names})")
    parent, _ = read_preset(base_path, chain)
    return merge(parent, data), path


def kind_of(data: dict) -> str:
    """What a config mapping trains: ``robot`` (``task: robot``), ``ppo`` (``algo: ppo``), ``field-fit`` (``algo:
    field-fit``: the field's cost map), ``occupancy`` (``algo: occupancy``: the occupancy network) or
    ``supervised``."""
    task, algo = data.get("task"), data.get("algo")
    if task is not None and task != "robot":
        raise ConfigError(f"task = {task!r}: expected robot (or no task: a grid run)")
    if algo is not None and algo not in ("ppo", "field-fit", "occupancy", "supervised"):
        raise ConfigError(f"algo = {algo!r}: expected ppo, field-fit or occupancy (or no algo: supervised training)")
    if task == "robot":
        if algo is not None:
            raise ConfigError(f"algo = {algo!r}: a task: robot config takes no algo")
        return "robot"
    return algo if algo in KINDS else "supervised"


def read_kind(source: str | Path) -> tuple[str, dict, Path]:
    """``(kind, mapping, file)`` of a preset path or name (:func:`read_preset`, then :func:`kind_of`)."""
    data, path = read_preset(source)
    try:
        return kind_of(data), data, path
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


# ---------------------------------------------------------------------------- mapping -> dataclass


def hints(cls) -> dict[str, Any]:
    """Field name -> type of a dataclass (the annotations resolved)."""
    return typing.get_type_hints(cls)


def _item_type(tp: Any) -> Any:
    return typing.get_args(tp)[0]


def _is_dataclass_tuple(tp: Any) -> bool:
    return typing.get_origin(tp) is tuple and dataclasses.is_dataclass(_item_type(tp))


def coerce(value: Any, tp: Any, where: str) -> Any:
    """``value`` (from YAML) checked against type ``tp``; ConfigError naming ``where``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(tp)
        if value is None and type(None) in options:
            return None
        inner = [o for o in options if o is not type(None)]
        return coerce(value, inner[0], where)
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
    if _is_dataclass_tuple(tp):
        return _dataclass_list(value, _item_type(tp), where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} = {value!r}: expected a list")
        return tuple(coerce(v, _item_type(tp), f"{where}.{i}") for i, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        return build(tp, value, where)
    raise ConfigError(f"{where}: unsupported field type {tp}")  # pragma: no cover


def _dataclass_list(value: Any, cls, where: str) -> tuple:
    """A list of ``cls`` entries: each a mapping of its fields, or (when ``cls`` has a ``kind``) a kind name."""
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{where} = {value!r}: expected a list of models")
    out = []
    for i, item in enumerate(value):
        if isinstance(item, str) and "kind" in hints(cls):
            item = {"kind": item}
        out.append(build(cls, item, f"{where}.{i}"))
    return tuple(out)


def build(cls, data: Any, where: str = "", base=None):
    """A ``cls`` from a mapping, starting from ``base`` (default ``cls()``); nested sections merge over base's."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'config'}: expected a mapping, got {data!r}")
    fields = hints(cls)
    base = base if base is not None else cls()
    changes = {}
    for key, value in data.items():
        path = f"{where}.{key}" if where else str(key)
        if key not in fields:
            raise ConfigError(f"unknown config key {path!r} (known: {', '.join(fields)})")
        tp = fields[key]
        if dataclasses.is_dataclass(tp):
            changes[key] = build(tp, value, path, getattr(base, key))
        else:
            changes[key] = coerce(value, tp, path)
    return dataclasses.replace(base, **changes)


# ---------------------------------------------------------------------------- dataclass -> mapping


def to_dict(cfg: Any) -> dict:
    """Plain dict (lists, not tuples) of a config dataclass, as written to a run folder's YAML."""

    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        return v

    return plain(cfg)


def to_yaml(cfg: Any) -> str:
    """The YAML text of a config dataclass."""
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)


def differences(a: Any, b: Any, ignore: tuple[str, ...] = ()) -> list[tuple[str, Any, Any]]:
    """``[(dotted key, value in a, value in b)]`` where two configs (dataclasses or dicts) differ (``ignore``
    skipped: a dotted key or a whole section)."""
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

    walk(a if isinstance(a, dict) else to_dict(a), b if isinstance(b, dict) else to_dict(b), "")
    return out


# ---------------------------------------------------------------------------- --set key=value


def _shown(text: str) -> Any:
    """The value an error message shows for command-line ``text``: what YAML reads there (``2``, ``'x'``)."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return value if isinstance(value, (str, int, float, bool)) else text


def parse_text(text: str, tp: Any, where: str) -> Any:
    """A command-line string parsed by the field type ``tp``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        if text.strip().lower() in ("none", "null", ""):
            return None
        inner = [o for o in typing.get_args(tp) if o is not type(None)]
        return parse_text(text, inner[0], where)
    if tp is bool:
        low = text.strip().lower()
        if low in ("true", "yes", "on", "1"):
            return True
        if low in ("false", "no", "off", "0"):
            return False
        raise ConfigError(f"{where} = {_shown(text)!r}: expected true or false")
    if tp is int:
        try:
            return int(text)
        except ValueError:
            raise ConfigError(f"{where} = {_shown(text)!r}: expected an integer") from None
    if tp is float:
        try:
            return float(text)
        except ValueError:
            raise ConfigError(f"{where} = {_shown(text)!r}: expected a number") from None
    if tp is str:
        return text
    if origin is tuple:
        item = _item_type(tp)
        body = text.strip().strip("[]()")
        parts = [p.strip() for p in body.split(",") if p.strip()]
        return tuple(parse_text(p, item, f"{where}.{i}") for i, p in enumerate(parts))
    raise ConfigError(f"{where}: cannot be set from the command line")  # pragma: no cover


def apply_set(cfg: Any, assignment: str) -> Any:
    """``cfg`` (a config dataclass) with one ``dotted.key=value`` override applied (not validated).

    A list of sections (``models``) takes ``models=lstm,mlp`` (kinds with default settings) and
    ``models.0.hidden`` or ``models.lstm.hidden`` (by position or by name).
    """
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment!r}: expected key=value")
    key, text = (s.strip() for s in assignment.split("=", 1))
    parts = key.split(".")
    if not all(parts):
        raise ConfigError(f"--set {assignment!r}: bad key {key!r}")
    return _set_in(cfg, parts, text, key)


def _set_in(obj: Any, parts: list[str], text: str, full: str) -> Any:
    fields = hints(type(obj))
    head = parts[0]
    if head not in fields:
        prefix = full[: len(full) - len(".".join(parts))].rstrip(".")
        where = f" in {prefix}" if prefix else ""
        raise ConfigError(f"unknown config key {full!r}: no field {head!r}{where} (known: {', '.join(fields)})")
    tp = fields[head]
    if dataclasses.is_dataclass(tp):
        if len(parts) == 1:
            raise ConfigError(f"{full!r} is a section; set one of its fields ({', '.join(hints(tp))})")
        return dataclasses.replace(obj, **{head: _set_in(getattr(obj, head), parts[1:], text, full)})
    if _is_dataclass_tuple(tp):
        return dataclasses.replace(obj, **{head: _set_list(getattr(obj, head), _item_type(tp), parts[1:], text,
                                                           full)})
    if len(parts) > 1:
        raise ConfigError(f"unknown config key {full!r}: {head!r} has no fields")
    return dataclasses.replace(obj, **{head: parse_text(text, tp, full)})


def _entry_key(entry: Any) -> str:
    return entry.model_key if hasattr(entry, "model_key") else str(getattr(entry, "name", ""))


def _set_list(entries: tuple, cls, parts: list[str], text: str, full: str) -> tuple:
    if not parts:
        from jaxnav.agents.config import MODEL_KINDS  # the one list of sections today: models

        kinds = [k.strip() for k in text.split(",") if k.strip()]
        for k in kinds:
            if k not in MODEL_KINDS:
                raise ConfigError(f"{full} = {text!r}: {k!r} is not one of {', '.join(MODEL_KINDS)}")
        return tuple(cls(kind=k) for k in kinds)
    selector, rest = parts[0], parts[1:]
    keys = [_entry_key(e) for e in entries]
    if selector.isdigit():
        index = int(selector)
        if index >= len(entries):
            raise ConfigError(f"{full!r}: there are only {len(entries)} models")
    elif selector in keys:
        index = keys.index(selector)
    else:
        raise ConfigError(f"{full!r}: no model {selector!r} (models: {', '.join(keys)})")
    if not rest:
        raise ConfigError(f"{full!r}: name a model field, e.g. models.{selector}.hidden")
    out = list(entries)
    out[index] = _set_in(out[index], rest, text, full)
    return tuple(out)


# ---------------------------------------------------------------------------- the whole way


def load(cls, validate, source: str | Path | dict | None = None, sets: list[str] | tuple[str, ...] = (),
         base=None):
    """A validated ``cls``: the preset ``source`` (path, name or an already-read mapping; None: none) over
    ``base`` (default ``cls()``), then each ``--set``; ConfigError naming the file or the key."""
    where = None
    if isinstance(source, dict):
        data = source
    elif source is not None:
        data, where = read_preset(source)
    else:
        data = {}
    try:
        cfg = validate(build(cls, data, "", base))
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}" if where is not None else str(err)) from None
    for s in sets:
        cfg = validate(apply_set(cfg, s))
    return cfg
