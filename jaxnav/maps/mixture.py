"""Training folders that mix generated map kinds in stated proportions.

A *mix* is text ``KIND[-PARAM]:COUNT,...`` (e.g. ``maze:2,random:2,rooms:2,caves:2,open-10:1``):
``COUNT`` training maps of each kind (:data:`jaxnav.maps.generators.MAP_KINDS`). Without ``-PARAM``
the maps of an entry take the kind's parameters of :data:`MIX_PARAMS` in turn (``maze:2``
is one maze-4 and one maze-2, the paper's training categories). Validation gets one more
map of every kind in the mix (its first parameter). Map indices count up per kind over the
whole mix (training first), so no two maps share a random stream.

A mixture folder holds the ``NAME.map`` / ``NAME.map.scen`` pairs and ``splits.json``
(:data:`SPLITS_FILE`) naming the training and validation maps, which
:func:`jaxnav.data.streams.pick_split_maps` reads, so ``python -m jaxnav.train --maps FOLDER``
trains on it. :func:`mixture_maps` builds a mix once into the cache (like
:func:`jaxnav.maps.generators.default_maps`), which is what the config field ``data.mix`` uses.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from jaxnav.errors import JaxnavError
from jaxnav.fileio import atomic_write_text
from jaxnav.maps import generators
from jaxnav.maps.generators import (
    DEFAULT_MAX_BUCKET,
    DEFAULT_SEED,
    GENERATOR_VERSION,
    MAP_KINDS,
    MapSpec,
)
from jaxnav.progress import progress_bar

SPLITS_FILE = "splits.json"  # in a maps folder: {"train": [names], "val": [names]}, read by data.dataset

MIX_SIZE = 256  # side of the mixture maps (the Dragon Age maps are 21 to 939 cells a side)
MIX_PARAMS: dict[str, tuple[int, ...]] = {
    "maze": (4, 2),  # the paper's training corridor widths (maze-8 is a test family)
    "random": (25, 40),  # the paper's training fills
    "rooms": (4, 2, 6),  # usual widest door
    "caves": (45, 42, 48),  # initial fill %
    "open": (10, 20, 30),  # obstacle density %
}
MixEntry = tuple[str, "int | None", int]  # (kind, param or None, count)


def parse_mix(text: str) -> tuple[MixEntry, ...]:
    """``"maze:2,open-10:1"`` -> ``(("maze", None, 2), ("open", 10, 1))``; JaxnavError naming the bad part."""
    if not isinstance(text, str) or not text.strip():
        raise JaxnavError(f"mix {text!r}: expected KIND[-PARAM]:COUNT,... (kinds: {', '.join(MAP_KINDS)})")
    out = []
    for part in text.split(","):
        part = part.strip()
        head, sep, count = part.partition(":")
        kind, dash, param = head.strip().partition("-")
        if not sep or kind not in MAP_KINDS or not count.strip().isdigit() or int(count) < 1 \
                or (dash and not param.strip().isdigit()):
            raise JaxnavError(f"mix {text!r}: bad entry {part!r} (expected KIND[-PARAM]:COUNT with COUNT >= 1, "
                              f"kinds: {', '.join(MAP_KINDS)})")
        out.append((kind, int(param) if dash else None, int(count)))
    return tuple(out)


def format_mix(entries: tuple[MixEntry, ...]) -> str:
    """The canonical text of parsed entries (``parse_mix`` inverse)."""
    return ",".join(f"{k}{'' if p is None else f'-{p}'}:{n}" for k, p, n in entries)


def mixture_specs(mix: str, size: int = MIX_SIZE) -> dict[str, tuple[MapSpec, ...]]:
    """split ("train", "val") -> the MapSpecs of ``mix``."""
    entries = parse_mix(mix)
    if size < 32:
        raise JaxnavError(f"mixture map size must be >= 32, got {size}")
    next_index: dict[str, int] = {}
    train = []
    first_param: dict[str, int] = {}
    for kind, param, count in entries:
        for i in range(count):
            p = param if param is not None else MIX_PARAMS[kind][i % len(MIX_PARAMS[kind])]
            first_param.setdefault(kind, p)
            index = next_index.get(kind, 0)
            next_index[kind] = index + 1
            train.append(MapSpec(kind, p, index, size))
    val = tuple(MapSpec(kind, first_param[kind], next_index[kind], size) for kind in first_param)
    return {"train": tuple(train), "val": val}


def _write_splits(folder: Path, specs: dict[str, tuple[MapSpec, ...]], mix: str, seed: int, size: int) -> None:

    doc = {split: [s.name for s in v] for split, v in specs.items()}
    doc.update(mix=format_mix(parse_mix(mix)), seed=int(seed), size=int(size), generator_version=GENERATOR_VERSION)
    atomic_write_text(folder / SPLITS_FILE, json.dumps(doc, indent=1) + "\n")


def write_mixture(folder: str | Path, mix: str, seed: int = DEFAULT_SEED, size: int = MIX_SIZE,
                  max_bucket: int = DEFAULT_MAX_BUCKET, verbose: bool = False) -> dict[str, list[Path]]:
    """Generate every map of ``mix`` into ``folder`` with ``splits.json``; split -> ``.map.scen`` paths."""
    folder = Path(folder)
    specs = mixture_specs(mix, size)
    out: dict[str, list[Path]] = {}
    for split, split_specs in specs.items():
        out[split] = []
        for spec in split_specs:
            grid, scen = generators.generate_pair(spec, seed, max_bucket=max_bucket)
            out[split].append(generators.write_pair(folder, grid, scen))
            if verbose:
                print(f"{out[split][-1]}: {split}, {grid.height}x{grid.width}, "
                      f"{1 - grid.blocked.mean():.4f} free, {len(scen)} problems")
    _write_splits(folder, specs, mix, seed, size)
    return out


def mixture_folder(mix: str, size: int = MIX_SIZE, root: str | Path | None = None, seed: int = DEFAULT_SEED) -> Path:
    """Where :func:`mixture_maps` keeps ``mix``: ``<cache>/maps/mix-v<V>-seed<S>-<size>-<hash of the mix>``."""
    from jaxnav.fileio import cache_dir

    key = hashlib.sha256(format_mix(parse_mix(mix)).encode()).hexdigest()[:12]
    return cache_dir(root) / "maps" / f"mix-v{GENERATOR_VERSION}-seed{int(seed)}-{int(size)}-{key}"


def mixture_maps(mix: str, size: int = MIX_SIZE, root: str | Path | None = None, seed: int = DEFAULT_SEED,
                 progress: bool = False) -> Path:
    """The cached folder of ``mix`` (generated once; pairs checked against a manifest of checksums)."""
    folder = mixture_folder(mix, size, root, seed)
    specs = mixture_specs(mix, size)
    manifest_path = folder / "manifest.json"
    try:
        manifest = json.loads(manifest_path.read_text())
        manifest = manifest if isinstance(manifest, dict) else {}
    except (FileNotFoundError, ValueError, UnicodeDecodeError):
        manifest = {}
    todo = [s for split in specs.values() for s in split if not generators._pair_ok(folder, s.name, manifest)]
    for spec in progress_bar(todo, desc="generating mixture maps", unit="map", enabled=progress and bool(todo)):
        grid, scen = generators.generate_pair(spec, seed)
        generators.write_pair(folder, grid, scen)
        manifest[spec.name] = {sfx: generators._sha256(folder / f"{spec.name}{sfx}") for sfx in (".map", ".map.scen")}
        atomic_write_text(manifest_path, json.dumps(manifest, indent=1, sort_keys=True))
    _write_splits(folder, specs, mix, seed, size)
    return folder
