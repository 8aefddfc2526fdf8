"""The user-facing error type and the command-line wrapper that reports it on one line."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path


class JaxnavError(Exception):
    """A user mistake (bad file, bad value, bad config): reported as one line, exit status 2."""


class MapFormatError(JaxnavError):
    """A malformed Moving AI ``.map`` or ``.map.scen`` file; the message names file and line."""

    def __init__(self, path: str | Path, line: int | None, message: str):
        self.path = str(path)
        self.line = line
        self.message = message
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


class ConfigError(JaxnavError):
    """A bad configuration value, key or file."""


class InputError(JaxnavError, ValueError):
    """A bad value handed to a library function (a shape, a cell, a weight, a model setting); also a ValueError."""


class CheckpointUnreadable(JaxnavError):
    """A complete checkpoint whose files cannot be read back (damaged on disk)."""


class CacheWarning(UserWarning):
    """A cache file was unreadable, corrupted or stale and is being rebuilt."""


def cli_main(fn: Callable[..., int | None]) -> Callable[..., int]:
    """Wrap a ``main(argv)`` so a :class:`JaxnavError` prints ``error: ...`` on stderr and exits 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs) -> int:
        try:
            code = fn(*args, **kwargs)
        except JaxnavError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
        return 0 if code is None else int(code)

    return wrapper
