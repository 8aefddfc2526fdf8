"""``python -m jaxnav.generate``: write seeded Moving AI-style maze, random and game-like maps with scenario files (see :mod:`jaxnav.maps.generate`)."""

from __future__ import annotations

import sys

from jaxnav.maps.generate import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
