"""``python -m jaxnav.generate OUT_DIR``: write seeded Moving AI-style maze, random and game-like maps with
scenario files, or a training mixture of them (library: :mod:`jaxnav.maps.generators`, :mod:`jaxnav.maps.mixture`)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from jaxnav.cli import ArgumentParser, nonneg_int, positive_int
from jaxnav.errors import JaxnavError, cli_main
from jaxnav.maps.generators import (
    DEFAULT_MAX_BUCKET,
    DEFAULT_PARAMS,
    DEFAULT_SEED,
    MAP_KINDS,
    PER_BUCKET,
    MapSpec,
    generate_pair,
    write_pair,
)
from jaxnav.maps.mapio import read_map, read_scen


def _percent(text: str) -> int:
    value = nonneg_int(text)
    if value >= 100:
        raise argparse.ArgumentTypeError(f"{text!r} must be a percentage in 0..99")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m jaxnav.generate``."""
    p = ArgumentParser(prog="python -m jaxnav.generate",
                description="Write seeded Moving AI-style maps and .map.scen files.")
    p.add_argument("out_dir", type=Path, help="folder to write NAME.map and NAME.map.scen into")
    p.add_argument("--kind", choices=MAP_KINDS, default="maze", help=f"{' | '.join(MAP_KINDS)} (default maze)")
    p.add_argument("--param", type=nonneg_int, default=None,
                   help="the kind's parameter (maze: --width, random: --fill; rooms: door width, caves: "
                        "initial fill %%, open: obstacle %%; defaults "
                        + ", ".join(f"{k} {v}" for k, v in DEFAULT_PARAMS.items()) + ")")
    p.add_argument("--mix", default=None, metavar="KIND[-P]:N,...",
                   help="write a training folder mixing kinds (jaxnav.maps.mixture), e.g. maze:2,caves:2,open-10:1")
    p.add_argument("--width", type=positive_int, default=4, help="maze corridor width W (default 4)")
    p.add_argument("--fill", type=_percent, default=25, help="random map blocked percentage P (default 25)")
    p.add_argument("--size", type=positive_int, default=None,
                   help="map height and width (default 512; with --mix 256)")
    p.add_argument("--count", type=positive_int, default=1, help="number of maps, indices 0..N-1 (default 1)")
    p.add_argument("--first-index", type=nonneg_int, default=0, help="index N of the first map (default 0)")
    p.add_argument("--seed", type=nonneg_int, default=DEFAULT_SEED, help=f"seed (default {DEFAULT_SEED})")
    p.add_argument("--max-bucket", type=nonneg_int, default=DEFAULT_MAX_BUCKET,
                   help=f"last scenario bucket, lengths < 4*(B+1) (default {DEFAULT_MAX_BUCKET})")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    """``python -m jaxnav.generate``: write maps and scenarios, print one line per map."""
    args = build_parser().parse_args(argv)
    if args.out_dir.exists() and not args.out_dir.is_dir():
        raise JaxnavError(f"{args.out_dir}: exists and is not a folder")
    if args.mix is not None:
        from jaxnav.maps.mixture import MIX_SIZE, write_mixture

        write_mixture(args.out_dir, args.mix, args.seed, args.size or MIX_SIZE, max_bucket=args.max_bucket,
                      verbose=True)
        return 0
    param = {"maze": args.width, "random": args.fill}.get(args.kind, DEFAULT_PARAMS[args.kind])
    param = param if args.param is None else args.param
    for index in range(args.first_index, args.first_index + args.count):
        spec = MapSpec(args.kind, param, index, args.size or 512)
        t0 = time.perf_counter()
        grid, scen = generate_pair(spec, args.seed, max_bucket=args.max_bucket)
        path = write_pair(args.out_dir, grid, scen)
        # read back: what we wrote must be a valid benchmark pair
        read_scen(path, read_map(path.with_name(f"{grid.name}.map")))
        full = int(np.sum(np.bincount(scen.bucket) >= PER_BUCKET))
        print(f"{path}: {grid.height}x{grid.width}, {1 - grid.blocked.mean():.4f} free, "
              f"{len(scen)} problems in {full} full buckets, {time.perf_counter() - t0:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
