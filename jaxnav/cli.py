"""Command-line plumbing shared by every ``python -m jaxnav.*`` entry point.

:class:`ArgumentParser` reports a bad command line as one :class:`~jaxnav.errors.JaxnavError`
line (exit status 2 through :func:`~jaxnav.errors.cli_main`), and the ``type=`` validators
below name the bad value.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from jaxnav.errors import JaxnavError


class ArgumentParser(argparse.ArgumentParser):
    """argparse that raises :class:`JaxnavError` (one line) instead of printing usage and exiting."""

    error_type = JaxnavError

    def error(self, message):
        raise self.error_type(message)


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def nonneg_int(text: str) -> int:
    """An integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def existing_folder(text: str, what: str = "folder") -> Path:
    """A path to an existing folder (``what`` names it in the message, e.g. "maps folder")."""
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: no such {what}")
    return path
