"""``python -m jaxnav.diagnose --run RUN [--json]``: teacher-forced diagnostics of every model of a run on its
validation stream (the library: :mod:`jaxnav.evaluation.failures`)."""

from __future__ import annotations

import argparse
import json
import sys

from jaxnav.cli import ArgumentParser
from jaxnav.errors import cli_main
from jaxnav.evaluation.failures import __doc__ as _LIB_DOC
from jaxnav.evaluation.failures import diagnose_run, format_report


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m jaxnav.diagnose`` argument parser (bad flags: one ``error:`` line, exit 2)."""
    p = ArgumentParser(prog="python -m jaxnav.diagnose", description=_LIB_DOC.splitlines()[0])
    p.add_argument("--run", required=True, help="a run folder of python -m jaxnav.train")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    """``python -m jaxnav.diagnose``: print the diagnostics of every model of a run."""
    args = build_parser().parse_args(argv)
    report = diagnose_run(args.run)
    print(format_report(report))
    if args.json:
        print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
