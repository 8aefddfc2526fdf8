"""Files: atomic writes (a reader sees the old file or the new one, never half of one), JSON lines, the cache folder."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()  # what open() would give a new file (mkstemp makes 0600)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


CACHE_ENV_VAR = "JAXNAV_CACHE"


def cache_dir(root: str | Path | None = None) -> Path:
    """The cache folder: ``root``, else ``$JAXNAV_CACHE``, else the user cache folder."""
    if root is not None:
        return Path(root).expanduser()
    env = os.environ.get(CACHE_ENV_VAR)
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("jaxnav"))


def read_jsonl(path: str | Path) -> list[dict]:
    """The JSON objects of a JSON-lines file (e.g. ``metrics.jsonl``): blank lines and non-objects skipped,
    a missing file gives ``[]``, an unreadable line a one-line :class:`~jaxnav.errors.JaxnavError`."""
    from jaxnav.errors import JaxnavError

    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        return []
    records = []
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except ValueError:
            raise JaxnavError(f"{path}:{i}: unreadable JSON line") from None
        if isinstance(rec, dict):
            records.append(rec)
    return records
