"""``python -m jaxnav.ablation --stage LABEL=AGENT@RUN[,RUN...] ... [--beside A,...] [--out FILE.md]``: what each
stage of an agent adds, one table from several evaluation runs on the same problems (one run a seed), the planners
beside (the library: :mod:`jaxnav.reporting.stages`)."""

from __future__ import annotations

import argparse
import json
import sys

from jaxnav.cli import ArgumentParser
from jaxnav.errors import cli_main
from jaxnav.reporting.stages import VIEWS, ablation_table, parse_stage, write_ablation


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m jaxnav.ablation`` argument parser (bad flags: one ``error:`` line, exit 2)."""
    p = ArgumentParser(prog="python -m jaxnav.ablation",
                       description="What each stage of an agent adds: the success of AGENT in each stage's "
                                   "evaluated run folders (one a seed; mean and range), the planners beside, on the "
                                   "same problems (checked).")
    p.add_argument("--stage", action="append", required=True, metavar="LABEL=AGENT@RUN[,RUN...]",
                   help="a row: its label, the agent's name in the runs' results.json, the run folders (one a seed), "
                        "e.g. '+ network=planner11@runs/s0,runs/s1,runs/s2'; repeat for each stage, in order")
    p.add_argument("--beside", type=_names, default=["dstar-lite", "greedy"], metavar="A,...",
                   help="planners put beside the stages, from a run that evaluated them (default dstar-lite,greedy; "
                        "'' for none)")
    p.add_argument("--views", type=_names, default=list(VIEWS), metavar="V,...",
                   help=f"the columns, of {', '.join(VIEWS)} (default: all)")
    p.add_argument("--families", type=_names, default=None, metavar="F,...",
                   help="the families, in this order (default: the first run's)")
    p.add_argument("--out", default=None, metavar="FILE.md",
                   help="also write the table there and its JSON beside it (FILE.json), atomically")
    p.add_argument("--json", action="store_true", help="print the JSON form as the last line")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    """``python -m jaxnav.ablation``: print (and write) the table of the stages."""
    args = build_parser().parse_args(argv)
    table = ablation_table([parse_stage(s) for s in args.stage], beside=args.beside, views=args.views,
                     families=args.families)
    print(table.markdown())
    if args.out:
        md, js = write_ablation(table, args.out)
        print(f"wrote {md} and {js}", file=sys.stderr)
    if args.json:
        print(json.dumps(table.payload()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
