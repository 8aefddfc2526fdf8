"""``python -m jaxnav.astar``: solve scenario files with A* and compare with their listed optimal lengths (see :mod:`jaxnav.planning.astar`)."""

from __future__ import annotations

import sys

from jaxnav.planning.astar import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
