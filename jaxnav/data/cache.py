"""The on-disk cache: results computed once (datasets, A* labels) stored as checked ``.npz``.

Where: the ``root`` argument, else ``$JAXNAV_CACHE``, else
``platformdirs.user_cache_dir("jaxnav")``. What: one ``.npz`` per entry, named
``<kind>-<key>.npz`` where ``key`` is a hash of :data:`FORMAT_VERSION`, the kind and every
setting that changes the result (callers pass map fingerprints
(:meth:`jaxnav.maps.mapio.GridMap.fingerprint`), scenario hashes, sizes, seeds, label source).

Each file embeds its key parts (``__meta__``, JSON) and a SHA-256 checksum of its arrays'
names, dtypes, shapes and bytes plus the meta (``__checksum__``). A file that cannot be
read (truncated, flipped bytes), whose checksum does not match or whose meta differs from
what the caller expects (stale: another format version or a hash collision of names) is
reported with one :class:`CacheWarning` line and rebuilt, never used. Writes are atomic
(:func:`jaxnav.fileio.atomic_write_bytes`), so a crash leaves the old file or the new one.
"""

from __future__ import annotations

import hashlib
import io
import json
import warnings
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from jaxnav.errors import CacheWarning, InputError
from jaxnav.fileio import atomic_write_bytes, cache_dir

FORMAT_VERSION = 1  # bump when the layout or meaning of any cached entry changes
_META, _CHECKSUM = "__meta__", "__checksum__"


def _canonical(parts: Mapping) -> str:
    return json.dumps(parts, sort_keys=True, separators=(",", ":"), default=_json_default)


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (tuple, set, frozenset)):
        return list(value)
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot put {type(value).__name__} into a cache key")


def cache_meta(kind: str, parts: Mapping) -> dict:
    """The full meta of an entry: format version, kind and the caller's key parts (JSON-normal)."""
    return json.loads(_canonical({"format": FORMAT_VERSION, "kind": kind, "parts": dict(parts)}))


def cache_key(kind: str, parts: Mapping) -> str:
    """A 24-hex-digit hash of :func:`cache_meta`."""
    return hashlib.sha256(_canonical(cache_meta(kind, parts)).encode()).hexdigest()[:24]


def entry_path(kind: str, parts: Mapping, root: str | Path | None = None) -> Path:
    """The file of the entry ``kind`` with key ``parts``."""
    return cache_dir(root) / f"{kind}-{cache_key(kind, parts)}.npz"


def array_checksum(arrays: Mapping[str, np.ndarray], meta_text: str) -> str:
    """SHA-256 over the arrays (sorted by name: name, dtype, shape, bytes) and the meta text."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    h.update(meta_text.encode())
    return h.hexdigest()


def save(path: str | Path, arrays: Mapping[str, np.ndarray], meta: Mapping) -> None:
    """Write ``arrays`` and ``meta`` (JSON-able) as one checked ``.npz``, atomically."""
    arrays = {name: np.asarray(a) for name, a in arrays.items()}
    for name in arrays:
        if name.startswith("__"):
            raise InputError(f"array name {name!r} is reserved")
    meta_text = _canonical(meta)
    buf = io.BytesIO()
    np.savez(buf, **arrays, **{_META: np.array(meta_text), _CHECKSUM: np.array(array_checksum(arrays, meta_text))})
    atomic_write_bytes(path, buf.getvalue())


def load(path: str | Path, expect_meta: Mapping | None = None) -> dict[str, np.ndarray] | None:
    """The arrays of a checked ``.npz``; None (after one :class:`CacheWarning`) if it is
    corrupted or its meta is not ``expect_meta``; None (silently) if it does not exist."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
        meta_text = str(arrays.pop(_META))
        stored = str(arrays.pop(_CHECKSUM))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile) as err:
        _warn(path, f"unreadable ({type(err).__name__}: {err})".replace("\n", " "))
        return None
    if array_checksum(arrays, meta_text) != stored:
        _warn(path, "checksum mismatch (corrupted)")
        return None
    if expect_meta is not None and json.loads(meta_text) != json.loads(_canonical(expect_meta)):
        _warn(path, "stale (its settings or format version differ)")
        return None
    return arrays


def _warn(path: Path, why: str) -> None:
    warnings.warn(f"cache file {path}: {why}; rebuilding it", CacheWarning, stacklevel=3)


def cached(kind: str, parts: Mapping, build: Callable[[], Mapping[str, np.ndarray]],
           root: str | Path | None = None, refresh: bool = False) -> tuple[dict[str, np.ndarray], bool]:
    """``(arrays, hit)``: the entry ``kind``/``parts`` from the cache, or ``build()`` stored there.

    ``refresh=True`` rebuilds even when a valid entry exists.
    """
    path = entry_path(kind, parts, root)
    meta = cache_meta(kind, parts)
    if not refresh:
        arrays = load(path, meta)
        if arrays is not None:
            return arrays, True
    arrays = {name: np.asarray(a) for name, a in build().items()}
    save(path, arrays, meta)
    return arrays, False
