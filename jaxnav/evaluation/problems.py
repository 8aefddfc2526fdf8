"""Test problems: families of scenario files and the seeded, rule-based sampling of problems from them.

:func:`discover_families` groups the ``.map.scen`` files of the given folders into families
(:func:`family_of`: ``maze-W``, ``random-P`` or the name of the folder the file is in); :func:`select_maps` and
:func:`sample_problems` draw the test problems, seeded, under a :class:`SamplingRule` (``strict``: optimal
length in (0, L]; ``paper``: the first 400 lines of each file, optimal length 10..L), as
:class:`jaxnav.sim.problems.Problems` (the one problem batch; re-exported here).

:func:`split_of` is the held-apart dev / test split of a family's maps (choose settings on ``dev``, report on
``test``); :func:`split_families` applies it to every family and :func:`keep_families` keeps the named ones,
both before any map is drawn.
"""

from __future__ import annotations

import dataclasses
import re
import zlib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from jaxnav.errors import ConfigError, JaxnavError
from jaxnav.maps.mapio import Scenarios, find_scenario_files
from jaxnav.sim.problems import Problems

_MAZE = re.compile(r"maze\d+-(\d+)-\d+")


_RANDOM = re.compile(r"random\d+-(\d+)-\d+")


def family_of(map_name: str, folder_name: str) -> str:
    """``maze-W`` for ``maze512-W-N``, ``random-P`` for ``random512-P-N``, else ``folder_name``."""
    m = _MAZE.fullmatch(map_name)
    if m:
        return f"maze-{int(m.group(1))}"
    m = _RANDOM.fullmatch(map_name)
    if m:
        return f"random-{int(m.group(1))}"
    return folder_name


def _map_name_of_file(scen_path: Path) -> str:
    name = scen_path.name
    return name[: -len(".map.scen")] if name.endswith(".map.scen") else name


def discover_families(sources: Iterable[str | Path]) -> dict[str, list[Path]]:
    """``{family: [scenario files, sorted]}`` over ``sources`` (families sorted by name).

    A source is a folder (searched recursively for ``.map.scen`` files) or one ``.map.scen`` file. Each
    file's family is :func:`family_of` its map name and the name of the folder it sits in: any folder of
    ``.map``/``.map.scen`` pairs (``dao/``, ``bgmaps/``, ``wc3maps512/``, ...) is a family named after it,
    and the benchmark's mazes and random maps are grouped by corridor width or density.
    A folder that does not exist or holds no scenario file is a :class:`JaxnavError`.
    """
    families: dict[str, list[Path]] = {}
    for source in sources:
        source = Path(source)
        if source.is_file() and source.name.endswith(".map.scen"):
            files = [source]
        elif source.is_file():
            raise JaxnavError(f"{source}: not a folder and not a .map.scen file")
        else:
            files = find_scenario_files(source)
            if not files:
                raise JaxnavError(f"{source}: no .map.scen scenario files in this folder")
        for path in files:
            label = path.resolve().parent.name or str(path.parent)
            families.setdefault(family_of(_map_name_of_file(path), label), []).append(path)
    return {fam: sorted(set(paths)) for fam, paths in sorted(families.items())}


SPLITS = ("all", "dev", "test")  # the parts of the dev / test split (:func:`split_of`)


def split_of(names: Sequence[str], split: str) -> list[int]:
    """Indices into ``names``, ascending, of the maps in part ``split`` of the held-apart dev / test split.

    ``names`` are the map names of one family (:func:`family_of`; the split is made within each family). The
    rule: sort the family's maps by map name (as strings; equal names keep their given order) and number them
    0, 1, 2, ... in that order; ``dev`` keeps the maps at even positions (0, 2, 4, ...), ``test`` those at odd
    positions, ``all`` every map. ``dev`` and ``test`` are disjoint and together make ``all``; which part a map
    falls in depends only on the family's set of names (not on their given order, a seed or the files'
    contents), so the same maps always give the same split. ``dev`` is for choosing settings, ``test`` for
    reporting them. Pure; an unknown ``split`` is a :class:`ConfigError`.
    """
    if split not in SPLITS:
        raise ConfigError(f"split {split!r} is not one of {', '.join(SPLITS)}")
    if split == "all":
        return list(range(len(names)))
    order = sorted(range(len(names)), key=lambda i: (names[i], i))
    return sorted(order[0::2] if split == "dev" else order[1::2])


def split_families(families: Mapping[str, Sequence[Path]], split: str) -> dict[str, list[Path]]:
    """``{family: its scenario files in part split}`` (:func:`split_of` over each family's map names, the
    files' order kept); ``all`` gives every file. A family left with no map (one map under ``test``) is a
    one-line :class:`JaxnavError` naming it."""
    out: dict[str, list[Path]] = {}
    for family, paths in families.items():
        paths = list(paths)
        kept = [paths[i] for i in split_of([_map_name_of_file(Path(p)) for p in paths], split)]
        if not kept:
            raise JaxnavError(
                f"family {family}: its {len(paths)} map(s) leave none in the {split!r} part of the dev / test "
                "split (maps sorted by name: dev the even positions, test the odd ones); give it more maps, "
                "another --split or leave it out with --families")
        out[family] = kept
    return out


def keep_families(families: Mapping[str, Sequence[Path]], names: Sequence[str] | None) -> dict[str, list[Path]]:
    """Only the families named in ``names`` (in ``families``' order); ``None``: all of them. A name that is
    not one of ``families`` is a one-line :class:`ConfigError` naming it and listing those found."""
    if names is None:
        return {family: list(paths) for family, paths in families.items()}
    unknown = [name for name in names if name not in families]
    if unknown:
        which = ", ".join(repr(n) for n in unknown)
        raise ConfigError(f"unknown famil{'ies' if len(unknown) > 1 else 'y'} {which} in --families: the given "
                          f"maps have {', '.join(families) or 'none'}")
    wanted = set(names)
    return {family: list(paths) for family, paths in families.items() if family in wanted}


@dataclasses.dataclass(frozen=True)
class SamplingRule:
    """Which problems of a ``.scen`` are eligible: ``min_length <= optimal <= max_length``
    (``optimal > 0`` always: start and goal differ), among the first ``first_lines`` problems
    of each file when set."""

    max_length: float = 300.0
    min_length: float = 0.0
    first_lines: int | None = None

    def with_max(self, max_length: float) -> SamplingRule:
        """The same rule with another length limit."""
        return dataclasses.replace(self, max_length=float(max_length))

    def describe(self) -> str:
        """A short human text of the rule."""
        lo = f"{self.min_length:g}" if self.min_length > 0 else "0 (exclusive)"
        text = f"optimal length {lo} to {self.max_length:g}"
        if self.first_lines is not None:
            text += f", first {self.first_lines} lines of each .scen"
        return text


def strict_sampling(max_length: float = 300.0) -> SamplingRule:
    """Problems drawn uniformly from every line with optimal length in (0, L]."""
    return SamplingRule(max_length=float(max_length))


def paper_sampling(max_length: float = 300.0) -> SamplingRule:
    """The authors' rule: the first 400 lines of each ``.scen``, optimal length 10 to L."""
    return SamplingRule(max_length=float(max_length), min_length=10.0, first_lines=400)


def eligible(scen: Scenarios, rule: SamplingRule) -> np.ndarray:
    """bool[N]: which problems of ``scen`` the rule admits."""
    ok = (scen.optimal > 0) & (scen.optimal >= rule.min_length) & (scen.optimal <= rule.max_length)
    if rule.first_lines is not None:  # by position in the file, also when some problems were left out
        ok &= scen.positions() < rule.first_lines
    return ok


def _rng(seed: int, *words: str | int) -> np.random.Generator:
    """A generator keyed by the seed and stable words (family name, purpose), independent of order."""
    key = [int(seed) & 0xFFFFFFFF] + [zlib.crc32(w.encode()) if isinstance(w, str) else int(w) for w in words]
    return np.random.default_rng(key)


def select_maps(
    family: str, scens: Sequence[Scenarios], rule: SamplingRule, paths_per_map: int, maps_per_family: int, seed: int
) -> list[int]:
    """Indices into ``scens`` of the maps to test on, sorted: up to ``maps_per_family``
    drawn (seeded) among the maps with at least ``paths_per_map`` eligible problems, topped
    up from maps with fewer when too few have enough."""
    counts = np.array([int(eligible(s, rule).sum()) for s in scens])
    rng = _rng(seed, family, "maps")
    enough = np.flatnonzero(counts >= paths_per_map)
    some = np.flatnonzero((counts > 0) & (counts < paths_per_map))
    chosen = list(rng.permutation(enough)[:maps_per_family])
    if len(chosen) < maps_per_family:
        chosen += list(rng.permutation(some)[: maps_per_family - len(chosen)])
    return sorted(int(i) for i in chosen)


def _problems(family: str, scens: Sequence[Scenarios], picks: Sequence[tuple[int, np.ndarray]]) -> Problems:
    """Gather ``picks`` (scenario index, problem indices) into one :class:`Problems`."""
    picks = [(i, np.asarray(rows, np.int64)) for i, rows in picks if len(rows)]
    parts = [scens[i].take(rows) for i, rows in picks]

    def cat(field, dtype, shape):
        return np.concatenate([field(s) for s in parts]).astype(dtype) if parts else np.zeros(shape, dtype)

    return Problems(
        family=family,
        map_paths=tuple(str(scens[i].path) for i, _ in picks),
        map_names=tuple(scens[i].map_name for i, _ in picks),
        map_index=np.concatenate([np.full(len(s), j, np.int32) for j, s in enumerate(parts)]) if parts
        else np.zeros(0, np.int32),
        start=cat(lambda s: s.start, np.int32, (0, 2)),
        goal=cat(lambda s: s.goal, np.int32, (0, 2)),
        optimal=cat(lambda s: s.optimal, np.float64, (0,)),
        line=cat(lambda s: s.lines, np.int32, (0,)),
    )


def sample_problems(
    family: str,
    scens: Sequence[Scenarios],
    rule: SamplingRule,
    paths_per_map: int = 5,
    maps_per_family: int = 10,
    seed: int = 0,
) -> Problems:
    """The table problems: ``paths_per_map`` eligible problems (seeded, without replacement)
    from each of the maps :func:`select_maps` picks. Same seed, same problems."""
    if paths_per_map < 1 or maps_per_family < 1:
        raise ConfigError(f"paths per map and maps per family must be >= 1, got {paths_per_map}, {maps_per_family}")
    chosen = select_maps(family, scens, rule, paths_per_map, maps_per_family, seed)
    picks = []
    for i in chosen:
        rows = np.flatnonzero(eligible(scens[i], rule))
        rng = _rng(seed, family, "problems", scens[i].map_name)
        picks.append((i, np.sort(rng.choice(rows, size=min(paths_per_map, rows.size), replace=False))))
    problems = _problems(family, scens, picks)
    if len(problems) == 0:
        raise JaxnavError(f"family {family}: no problem with {rule.describe()} in its scenario files")
    return problems


def sample_pooled(family: str, scens: Sequence[Scenarios], rule: SamplingRule, count: int, seed: int) -> Problems:
    """Up to ``count`` problems drawn uniformly (seeded, without replacement) from all the
    eligible problems of ``scens`` pooled: the problems of one point of a curve."""
    pool = [(i, np.flatnonzero(eligible(s, rule))) for i, s in enumerate(scens)]
    owner = np.concatenate([np.full(rows.size, i) for i, rows in pool]) if pool else np.zeros(0, int)
    flat = np.concatenate([rows for _, rows in pool]) if pool else np.zeros(0, int)
    rng = _rng(seed, family, "curve", int(round(rule.max_length * 1000)))
    take = np.sort(rng.choice(flat.size, size=min(count, flat.size), replace=False))
    picks = [(i, flat[take][owner[take] == i]) for i in range(len(scens))]
    return _problems(family, scens, picks)


def sample_nested(
    family: str, scens: Sequence[Scenarios], rule: SamplingRule, limits: Sequence[float], count: int, seed: int
) -> tuple[Problems, dict[float, np.ndarray]]:
    """The problems of a whole success-vs-length curve, drawn once: ``(problems, {L: index})``.

    One seeded permutation of every problem eligible under ``rule.with_max(max(limits))``;
    the point at limit ``L`` takes the first ``count`` problems of that order with optimal
    length <= L, so each point is a uniform sample (without replacement) of its own eligible
    problems, and the points share problems (far fewer distinct problems to solve).
    """
    top = rule.with_max(max(limits))
    owner = np.concatenate([np.full(int(eligible(s, top).sum()), i) for i, s in enumerate(scens)])
    rows = np.concatenate([np.flatnonzero(eligible(s, top)) for s in scens])
    optimal = np.concatenate([s.optimal[eligible(s, top)] for s in scens])
    order = _rng(seed, family, "curve").permutation(rows.size)
    chosen: dict[float, np.ndarray] = {}
    for limit in limits:
        hits = order[optimal[order] <= limit][:count]
        chosen[float(limit)] = hits
    union = np.unique(np.concatenate(list(chosen.values()))) if chosen else np.zeros(0, int)
    picks = [(i, rows[union[owner[union] == i]]) for i in range(len(scens))]
    problems = _problems(family, scens, picks)
    # ``_problems`` keeps the union's order within each map; map flat positions to it.
    position = {(int(owner[u]), int(rows[u])): k for k, u in enumerate(_union_order(union, owner, rows))}
    index = {limit: np.array(sorted(position[(int(owner[u]), int(rows[u]))] for u in hits), np.int64)
             for limit, hits in chosen.items()}
    return problems, index


def _union_order(union: np.ndarray, owner: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``union`` in the order :func:`_problems` lays problems out: by map, then by row."""
    return union[np.lexsort((rows[union], owner[union]))]
