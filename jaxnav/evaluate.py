"""``python -m jaxnav.evaluate``: the paper's online tests, curves, pictures and the report of a run folder (see :mod:`jaxnav.evaluation.experiments`)."""

from __future__ import annotations

import sys

from jaxnav.evaluation.experiments import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
