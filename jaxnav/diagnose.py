"""``python -m jaxnav.diagnose``: teacher-forced diagnostics of a run on its validation stream (see :mod:`jaxnav.evaluation.diagnose`)."""

from __future__ import annotations

import sys

from jaxnav.evaluation.diagnose import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
