"""``python -m jaxnav.dataset``: build (or load from the cache) the Table I training and validation datasets
(the library: :mod:`jaxnav.data.streams`)."""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from jaxnav.cli import ArgumentParser, existing_folder, nonneg_int, positive_float, positive_int
from jaxnav.data.streams import LABELS, MAX_PATH_LENGTH, TRAIN_STEPS, VAL_STEPS, StepStream, build_datasets
from jaxnav.errors import CacheWarning, cli_main
from jaxnav.moves import MOVE_NAMES, NUM_MOVES


def split_summary(name: str, stream: StepStream, info: dict) -> str:
    """A readable multi-line summary of one split."""
    counts = stream.label_counts()
    share = counts / max(1, counts.sum())
    labels = "  ".join(f"{MOVE_NAMES[k]} {share[k]:.1%}" for k in range(NUM_MOVES))
    begin, end = stream.path_bounds()
    lengths = end - begin
    per_map = np.bincount(stream.map_index, minlength=len(stream.map_names))
    maps = ", ".join(f"{n} ({c})" for n, c in zip(stream.map_names, per_map))
    cut = ", the last one cut to fit" if stream.last_path_cut else ""
    return (f"{name}: {len(stream)} steps, {stream.num_paths} paths{cut} (mean {lengths.mean():.1f} steps), "
            f"labels from {stream.label_source}, cache {info['cache']}, {info['seconds']:.2f} s\n"
            f"  maps (steps): {maps}\n"
            f"  labels: {labels}\n"
            f"  cache file: {info['file']}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m jaxnav.dataset``."""
    p = ArgumentParser(prog="python -m jaxnav.dataset",
                description="Build (or load from the cache) the Table I training and validation datasets.")
    p.add_argument("--maps", type=existing_folder, default=None,
                   help="a Moving AI folder to draw the maps from (default: the embedded generated maps)")
    p.add_argument("--cache-dir", type=Path, default=None,
                   help="cache folder (default $JAXNAV_CACHE or the user cache)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="path sampling seed (default 0)")
    p.add_argument("--label-source", choices=LABELS, default="wastar",
                   help="action labels: wastar (weighted A* x25, the authors' teacher; default), "
                        "field (optimal, distance-field tie-break) or astar (optimal, A*'s path)")
    p.add_argument("--train-steps", type=positive_int, default=TRAIN_STEPS, help=f"default {TRAIN_STEPS}")
    p.add_argument("--val-steps", type=positive_int, default=VAL_STEPS, help=f"default {VAL_STEPS}")
    p.add_argument("--max-length", type=positive_float, default=MAX_PATH_LENGTH,
                   help=f"longest optimal path kept (default {MAX_PATH_LENGTH:g})")
    p.add_argument("--range-cap", type=positive_float, default=None, help="cap each proximity range (default none)")
    p.add_argument("--rebuild", action="store_true", help="rebuild even if the cache holds the datasets")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    """``python -m jaxnav.dataset``: build or load both splits and print a summary."""
    args = build_parser().parse_args(argv)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("always", CacheWarning)
        warnings.showwarning = _one_line_warning
        data = build_datasets(maps=args.maps, cache_dir=args.cache_dir, label=args.label_source,
                              train_steps=args.train_steps, val_steps=args.val_steps,
                              max_path_length=args.max_length, seed=args.seed, range_cap=args.range_cap,
                              progress=not args.no_progress, refresh=args.rebuild)
    print(split_summary("training", data.train, data.info["train"]))
    print(split_summary("validation", data.val, data.info["val"]))
    print(f"total {time.perf_counter() - t0:.2f} s")
    return 0


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr if file is None else file)


if __name__ == "__main__":
    sys.exit(main())
