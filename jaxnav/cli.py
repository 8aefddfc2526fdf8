"""Command-line plumbing shared by every ``python -m jaxnav.*`` entry point.

:class:`ArgumentParser` reports a bad command line as one :class:`~jaxnav.errors.JaxnavError`
line (exit status 2 through :func:`~jaxnav.errors.cli_main`), and the ``type=`` validators
below name the bad value.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from jaxnav.errors import ConfigError, JaxnavError


class ArgumentParser(argparse.ArgumentParser):
    """argparse that raises :class:`JaxnavError` (one line) instead of printing usage and exiting."""

    error_type = JaxnavError

    def error(self, message):
        raise self.error_type(message)


class ConfigArgumentParser(ArgumentParser):
    """The parser of a command whose flags make a config: a bad command line is a :class:`ConfigError`."""

    error_type = ConfigError


def assignment(text: str) -> str:
    """A ``--set KEY=VALUE`` argument, checked to have a key (the value is parsed by the config reader)."""
    if "=" not in text or not text.split("=", 1)[0].strip():
        raise argparse.ArgumentTypeError(f"{text!r}: expected key=value, e.g. train.epochs=3")
    return text


def _checked(text: str, convert, ok, what: str):
    """``convert(text)`` if it parses and passes ``ok``, else an ArgumentTypeError "must be WHAT, got 'TEXT'"."""
    try:
        value = convert(text)
    except ValueError:
        value = None
    if value is None or not ok(value):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _checked(text, int, lambda v: v > 0, "a positive integer")


def nonneg_int(text: str) -> int:
    """An integer >= 0."""
    return _checked(text, int, lambda v: v >= 0, "an integer >= 0")


def positive_float(text: str) -> float:
    """A finite number > 0."""
    return _checked(text, float, lambda v: math.isfinite(v) and v > 0, "a positive number")


def nonneg_float(text: str) -> float:
    """A finite number >= 0."""
    return _checked(text, float, lambda v: math.isfinite(v) and v >= 0, "a finite number >= 0")


def existing_folder(text: str, what: str = "folder") -> Path:
    """A path to an existing folder (``what`` names it in the message, e.g. "maps folder")."""
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: no such {what}")
    return path
