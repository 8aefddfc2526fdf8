"""``python -m jaxnav.dataset``: build (or load from the cache) the Table I datasets and summarize them (see :mod:`jaxnav.data.dataset`)."""

from __future__ import annotations

import sys

from jaxnav.data.dataset import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
