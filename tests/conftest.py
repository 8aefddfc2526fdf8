"""Shared fixtures: the Moving AI benchmark folder and tiny hand-made maps."""

from __future__ import annotations

import atexit
import contextlib
import importlib.util
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

# One XLA compilation cache for the whole test session: the first pytest process (the xdist controller) makes an
# empty folder, its workers and every subprocess a test starts (commands, notebooks, jax.distributed processes)
# inherit it through the environment, so a program compiled by one of them is loaded, not compiled again, by the
# others. It starts empty on every run (a clean machine's timing) and goes with the session. Compiled programs
# are the same either way: only compile time changes.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _cache = tempfile.mkdtemp(prefix="jaxnav-test-xla-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)

# Compiling is most of what the suite does (hundreds of small programs, each run on a few steps), so the tests ask
# XLA's CPU backend for its cheapest code generation: the lowest LLVM optimization level, the classic loop emitters
# instead of the newer fusion emitters, and no XNNPACK rewrites. The same HLO and the same IEEE arithmetic (no fast
# math in any of them), compiled faster: a compile-bound sample of 3 files took 57 s at level 0 alone and 38-40 s
# with the two switches; the whole suite 611.7 s before and 422.7 s after (`pytest -n 2`, 2026-12-25, AMD), green
# both times, the bit-for-bit checks against the NumPy twins included. `JAXNAV_TEST_XLA_OPT=2
# JAXNAV_TEST_XLA_DEFAULT_CODEGEN=1 python -m pytest -n 2` runs it with XLA's default code generation (what users
# get). Inherited by the workers and every subprocess a test starts, before jax makes its backend.
_OPT_LEVEL = os.environ.get("JAXNAV_TEST_XLA_OPT", "0")
if _OPT_LEVEL not in ("0", "1", "2", "3"):
    raise SystemExit(f"error: JAXNAV_TEST_XLA_OPT must be 0, 1, 2 or 3 (XLA's LLVM optimization level), got {_OPT_LEVEL!r}")
_DEFAULT_CODEGEN = os.environ.get("JAXNAV_TEST_XLA_DEFAULT_CODEGEN", "0")
if _DEFAULT_CODEGEN not in ("0", "1"):
    raise SystemExit(f"error: JAXNAV_TEST_XLA_DEFAULT_CODEGEN must be 0 or 1, got {_DEFAULT_CODEGEN!r}")
_OPT_FLAG = f"--xla_backend_optimization_level={_OPT_LEVEL}" + (
    "" if _DEFAULT_CODEGEN == "1" else " --xla_cpu_use_fusion_emitters=false --xla_cpu_use_xnnpack=false")
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_OPT_FLAG}".strip()


def xla_env(env: dict, devices: int | None = None) -> dict:
    """``env`` (a subprocess's environment) with ``XLA_FLAGS`` the suite's optimization level and, when ``devices``
    is given, that many host devices (else XLA's default of one)."""
    count = "" if devices is None else f" --xla_force_host_platform_device_count={devices}"
    return {**env, "XLA_FLAGS": _OPT_FLAG + count}


@contextlib.contextmanager
def benchmark_module(filename: str):
    """``benchmarks/<filename>`` loaded as a module, its folder on ``sys.path`` meanwhile (as when it runs as a
    script: its sibling imports resolve)."""
    folder = REPO / "benchmarks"
    sys.path.insert(0, str(folder))
    try:
        spec = importlib.util.spec_from_file_location(f"bench_{Path(filename).stem}", folder / filename)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.path.remove(str(folder))


def movingai_root() -> Path:
    """``$JAXNAV_MOVINGAI``, or ``../shared/movingai`` beside the repository root."""
    return Path(os.environ.get("JAXNAV_MOVINGAI", REPO.parent / "shared" / "movingai")).resolve()


@pytest.fixture(scope="session")
def movingai() -> Path:
    """The benchmark folder. In CI (``CI`` set) a missing folder is a failure, never a skip."""
    root = movingai_root()
    if not (root / "dao").is_dir():
        if os.environ.get("CI"):
            pytest.fail(f"Moving AI benchmark folder not found at {root} (set JAXNAV_MOVINGAI)")
        pytest.skip(f"Moving AI benchmark folder not found at {root} (set JAXNAV_MOVINGAI)")
    return root


@pytest.fixture
def tiny_maze() -> np.ndarray:
    """A 5x5 map (bool[5, 5], True = blocked) with one wall and a gap."""
    rows = [
        ".....",
        ".@@@.",
        ".@...",
        ".@.@.",
        "...@.",
    ]
    return np.array([[ch == "@" for ch in row] for row in rows])


# ---------------------------------------------------------------------------- the benchmark's earlier release

# A Warcraft III-like map with every terrain character: a river of water (W) with a land notch at (row 2,
# col 6), swamp (S), grass (G), trees (T), out of bounds (@, O). Problems on land must go round the river
# (water is not passable from land); problems on water stay on it, corners included.
TERRAIN_ROWS = [
    "..S..WW.....",
    ".T...WW..O..",
    "..@..W...T..",
    ".....WW.G...",
    ".....WW.....",
    "..G.........",
    "@@....S....@",
]
# (row, col) start and goal of the water problems of the fixture (all reachable on water)
WATER_PROBLEMS = [((1, 6), (3, 6)), ((0, 5), (4, 6)), ((4, 5), (0, 6))]


def random_scenarios(maps, per_map: int, rng: np.random.Generator, accept=lambda length, cells: True):
    """A :class:`~jaxnav.sim.bank.ScenarioBatch` of ``per_map`` random reachable problems on each of ``maps``
    (bool[H, W] each), A* solved by the slow :func:`jaxnav.testing.paths.astar_python`; a drawn (start, goal) is kept
    when ``accept(length, cells)`` holds."""
    import math

    from jaxnav.sim.bank import ScenarioBatch
    from jaxnav.testing.paths import astar_python

    rows = []
    for m, blocked in enumerate(maps):
        free = np.argwhere(~blocked)
        while sum(r[0] == m for r in rows) < per_map:
            s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
            length, _, cells = astar_python(blocked, s, g)
            if math.isfinite(length) and accept(length, cells):
                rows.append((m, s, g, length, len(cells) - 1))
    return ScenarioBatch(map_index=np.array([r[0] for r in rows], np.int32),
                         start=np.array([r[1] for r in rows], np.int32), goal=np.array([r[2] for r in rows], np.int32),
                         optimal=np.array([r[3] for r in rows], np.float32),
                         astar_steps=np.array([r[4] for r in rows], np.int32))


def legacy_problems(rows, water_problems=(), count: int = 24, seed: int = 0):
    """``[(start, goal, length)]``: ``count`` seeded land problems (start != goal, reachable) and
    ``water_problems``, lengths from :func:`jaxnav.testing.paths.terrain_dijkstra` (the slow character rule)."""
    import math

    from jaxnav.testing.paths import terrain_dijkstra

    land = [(r, c) for r, row in enumerate(rows) for c, ch in enumerate(row) if ch in ".GS"]
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        i, j = rng.integers(0, len(land), 2)
        length = terrain_dijkstra(rows, land[i], land[j])
        if i != j and math.isfinite(length):
            out.append((land[i], land[j], length))
    return out + [(s, g, terrain_dijkstra(rows, s, g)) for s, g in water_problems]


def write_legacy_pair(folder: Path, name: str, rows, problems) -> Path:
    """``folder/NAME.map`` and a ``version 1.0`` ``NAME.map.scen`` as the benchmark's earlier release wrote them
    (map field ``maps/FOLDER/NAME.map``, lengths with 2 decimals); returns the scenario file."""
    folder.mkdir(parents=True, exist_ok=True)
    height, width = len(rows), len(rows[0])
    (folder / f"{name}.map").write_text(f"type octile\nheight {height}\nwidth {width}\nmap\n" + "\n".join(rows) + "\n")
    lines = ["version 1.0"]
    for (sr, sc), (gr, gc), length in problems:
        lines.append(f"{int(length // 4)}\tmaps/{folder.name}/{name}.map\t{width}\t{height}\t{sc}\t{sr}\t{gc}\t{gr}\t"
                     f"{length:.2f}")
    path = folder / f"{name}.map.scen"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def legacy_maps(tmp_path) -> Path:
    """A folder with ``wc3maps512/lakeside`` (water; 24 land and 3 water problems) and ``bgmaps/AR0000SR`` (no
    water, 16 problems), in the earlier release's format."""
    root = tmp_path / "legacy"
    write_legacy_pair(root / "wc3maps512", "lakeside", TERRAIN_ROWS, legacy_problems(TERRAIN_ROWS, WATER_PROBLEMS))
    dry = [row.replace("W", "T") for row in TERRAIN_ROWS]
    write_legacy_pair(root / "bgmaps", "AR0000SR", dry, legacy_problems(dry, count=16, seed=1))
    return root


@pytest.fixture
def terrain_rows() -> list[str]:
    """The text rows of ``legacy_maps``' ``lakeside`` map (:data:`TERRAIN_ROWS`)."""
    return list(TERRAIN_ROWS)


def write_split_plan_maps(folder: Path, size: int, paths: int, max_bucket: int) -> Path:
    """``folder`` (created) filled with the 8 generated maps Table I's split plan asks for (three maze-4, two maze-2,
    two random-25, one random-40), each ``size`` cells a side with ``paths`` problems per bucket up to ``max_bucket``."""
    from jaxnav.maps.generators import MapSpec, generate_pair, write_pair

    folder.mkdir(parents=True, exist_ok=True)
    specs = [MapSpec("maze", 4, i, size) for i in range(3)] + [MapSpec("maze", 2, i, size) for i in range(2)] \
        + [MapSpec("random", 25, i, size) for i in range(2)] + [MapSpec("random", 40, 0, size)]
    for spec in specs:
        write_pair(folder, *generate_pair(spec, paths, max_bucket=max_bucket))
    return folder


def rewound_copy(run: Path, copy: Path, keep_through: int) -> Path:
    """A copy of the finished run folder ``run`` cut back to a crash after checkpoint ``keep_through``: the later
    checkpoints, ``summary.json`` and the saved models (if any) removed, ready for ``--resume``."""
    shutil.copytree(run, copy)
    for p in (copy / "checkpoints").iterdir():
        if p.name.isdigit() and int(p.name) > keep_through:
            shutil.rmtree(p)
    (copy / "summary.json").unlink()
    shutil.rmtree(copy / "models", ignore_errors=True)
    return copy


def untrained_lstm_run(folder: Path, name: str, seed: int = 0) -> Path:
    """A run folder as :mod:`jaxnav.training.trainer` writes it, with one untrained paper LSTM (initialised from
    ``seed``): what the evaluation's tables need of a grid run. ``folder`` is made if absent."""
    import json

    import jax

    from jaxnav.agents.config import ModelConfig
    from jaxnav.agents.networks import init_params
    from jaxnav.training import config as config_lib
    from jaxnav.training.runs import model_file, save_params

    folder.mkdir(parents=True, exist_ok=True)
    cfg = config_lib.Config(name=name, models=(ModelConfig(kind="lstm"),))
    (folder / "config.yaml").write_text(config_lib.to_yaml(cfg))
    (folder / "summary.json").write_text(json.dumps({"models": {}}))
    save_params(model_file(folder, "lstm"), init_params(cfg.models[0], jax.random.key(seed)))
    return folder


def pytest_collection_modifyitems(config, items):
    """The ``slow`` tests first (a stable sort: the rest keep their order). Under ``pytest -n 2`` the scheduler then
    starts the long end-to-end tests while the many short ones are still queued, and the short ones even out the two
    workers at the end; collected last, one long test could leave a worker running alone for a minute."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
