"""Benchmark: the batched 720-beam scanner (jaxnav.robot.lidar) against its NumPy reference, same run.

Maps: ``lab`` (configs/robot.yaml's open 10 x 7 m lab, 0.05 m cells) and ``office`` (a 16 x 10 m
floor with rooms along a corridor). Poses: ``--robots`` random free cell centres, random headings.
``ours`` is :func:`jaxnav.robot.lidar.make_scanner` (jitted; one robot's 720 beams vmapped at a
time, ``--chunk``); ``pool`` is :func:`jaxnav.robot.lidar.scan_pool` (all beams through
``--lanes`` lanes refilled as beams end; checked equal to ``ours``). ``two_lookups`` is ``ours`` on
the earlier :func:`jaxnav.robot.lidar.cast` (four gathers a step instead of one); ``ours_one_batch``
vmaps every beam of every robot at once (shown because it is the obvious way and is slower: a
vmapped traversal runs as long as its longest beam).
``reference`` is :func:`jaxnav.robot.lidar.cast_reference_np` (the tested NumPy reference: each beam
stepped by 0.001 cells) on the first ``--reference-beams`` beams. Compile time is measured apart
(``.lower().compile()``); run times are medians over ``--repeats``.

``--host-devices 2`` splits the robots over two XLA host devices (one per core) with ``shard_map``.

Run: ``python benchmarks/lidar.py [--json] [--robots N] [--host-devices 2]``; with ``--json`` the last line is one JSON
object with ``beams_per_s`` (ours on the lab map) and ``reference_beams_per_s``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import host_devices  # noqa: E402,F401  (--host-devices sets XLA_FLAGS: before jax is imported)

# isort: split

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


import jax
import jax.numpy as jnp

from jaxnav.robot import lidar
from jaxnav.robot.world import Pose, office_floor


def poses_for(blocked: np.ndarray, res: float, n: int, seed: int) -> Pose:
    rng = np.random.default_rng(seed)
    free = np.argwhere(~blocked)
    c = free[rng.integers(len(free), size=n)]
    return Pose(jnp.asarray((c[:, 1] + 0.5) * res, jnp.float32), jnp.asarray((c[:, 0] + 0.5) * res, jnp.float32),
                jnp.asarray(rng.uniform(-np.pi, np.pi, n), jnp.float32))


def time_compiled(fn, args, repeats: int) -> tuple[float, float]:
    """(compile seconds, median run seconds) of a jitted ``fn`` on ``args``."""
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - t0)
    return compile_s, statistics.median(runs)


def bench_map(name: str, world, robots: int, chunk: int, repeats: int, ref_beams: int, seed: int,
              lanes: int = 2048) -> dict:
    s = lidar.ScanSettings(resolution=world.resolution)
    sm = lidar.prepare(world.blocked, world.resolution)
    poses = poses_for(world.blocked, world.resolution, robots, seed)
    beams = robots * s.num_beams
    devices = jax.local_devices()
    if len(devices) > 1:  # robots split over host devices (one per core), each device casting chunk by chunk
        from jax.sharding import NamedSharding
        from jax.sharding import PartitionSpec as P

        mesh = jax.make_mesh((len(devices),), ("robots",))
        placed = jax.device_put(poses, NamedSharding(mesh, P("robots")))
        ours = jax.jit(jax.shard_map(lambda p: lidar.scan_many(sm, s, p, chunk), mesh=mesh,
                                     in_specs=P("robots"), out_specs=P("robots")))
        pool = jax.jit(jax.shard_map(lambda p: lidar.scan_pool(sm, s, p, lanes), mesh=mesh,
                                     in_specs=P("robots"), out_specs=P("robots")))
    else:
        ours, placed = lidar.make_scanner(sm, s, chunk), poses
        pool = jax.jit(lambda p: lidar.scan_pool(sm, s, p, lanes))
    comp, run = time_compiled(ours, (placed,), repeats)
    compp, runp = time_compiled(pool, (placed,), repeats)
    pool_diff = float(np.abs(np.asarray(pool(placed)) - np.asarray(ours(placed))).max())
    s2 = s._replace(method="two_lookups")
    comp2, run2 = time_compiled(lidar.make_scanner(sm, s2, chunk), (poses,), repeats)
    one = jax.jit(jax.vmap(lambda p: lidar.scan(sm, s, p)))
    comp1, run1 = time_compiled(one, (poses,), max(repeats // 2, 1))
    ranges = np.asarray(lidar.make_scanner(sm, s, chunk)(poses))
    angles = (np.asarray(poses.heading)[:, None] + lidar.beam_angles(s)[None]).ravel()
    ox = np.repeat(np.asarray(poses.x) / world.resolution, s.num_beams)
    oy = np.repeat(np.asarray(poses.y) / world.resolution, s.num_beams)
    pick = np.random.default_rng(seed + 1).choice(beams, size=min(ref_beams, beams), replace=False)
    t0 = time.perf_counter()
    ref = lidar.cast_reference_np(world.blocked, ox[pick], oy[pick], angles[pick], s.max_range / world.resolution)
    ref_s = time.perf_counter() - t0
    diff = ref * world.resolution - ranges.ravel()[pick]
    return {
        "map": name, "devices": len(devices), "shape": list(world.blocked.shape), "robots": robots, "beams": beams,
        "chunk": chunk,
        "compile_s": comp, "run_s": run, "beams_per_s": beams / run,
        "pool_lanes": lanes, "pool_compile_s": compp, "pool_run_s": runp, "pool_beams_per_s": beams / runp,
        "pool_max_abs_diff_m": pool_diff,
        "two_lookups_compile_s": comp2, "two_lookups_run_s": run2, "two_lookups_beams_per_s": beams / run2,
        "one_batch_compile_s": comp1, "one_batch_run_s": run1, "one_batch_beams_per_s": beams / run1,
        "reference_beams": len(pick), "reference_s": ref_s, "reference_beams_per_s": len(pick) / ref_s,
        "speedup": (beams / run) / (len(pick) / ref_s),
        "max_abs_diff_m": float(np.abs(diff).max()),
        "beyond_step_fraction": float((diff > 1e-3 * world.resolution + 1e-5).mean()),
        "mean_range_m": float(ranges.mean()),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=256)
    p.add_argument("--chunk", type=int, default=1)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--reference-beams", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--lanes", type=int, default=2048, help="lanes of the beam pool (scan_pool)")
    p.add_argument("--host-devices", type=int, default=None, help="split the CPU into N XLA host devices")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    maps = {"lab": office_floor(0, 10.0, 7.0, 0.05, rooms_per_side=0, furniture_per_room=6),
            "office": office_floor(0, 16.0, 10.0, 0.05, rooms_per_side=3, furniture_per_room=2)}
    rows = [bench_map(n, w, args.robots, args.chunk, args.repeats, args.reference_beams, args.seed, args.lanes)
            for n, w in maps.items()]
    print(f"jax {jax.__version__}, {len(jax.devices())} x {jax.devices()[0].platform}, {os.cpu_count()} CPUs, "
          f"load {os.getloadavg()[0]:.2f}")
    for r in rows:
        print(f"{r['map']:7s} {r['shape'][0]}x{r['shape'][1]}: ours {r['beams_per_s'] / 1e6:.2f} M beams/s "
              f"({r['robots']} robots x 720 beams in {r['run_s'] * 1e3:.1f} ms, compile {r['compile_s']:.2f} s); "
              f"pool of {r['pool_lanes']} lanes {r['pool_beams_per_s'] / 1e6:.2f} M beams/s "
              f"(compile {r['pool_compile_s']:.2f} s, max |diff| {r['pool_max_abs_diff_m']:.1e} m); "
              f"earlier two-look-up cast {r['two_lookups_beams_per_s'] / 1e6:.2f} M beams/s; "
              f"one batch {r['one_batch_beams_per_s'] / 1e6:.2f} M beams/s; reference "
              f"{r['reference_beams_per_s']:.0f} beams/s -> x{r['speedup']:.0f}; "
              f"max |diff| {r['max_abs_diff_m']:.2e} m, "
              f"{100 * r['beyond_step_fraction']:.2f}% beyond the reference step; mean range {r['mean_range_m']:.2f} m")
    if args.json:
        lab = rows[0]
        print(json.dumps({"beams_per_s": lab["beams_per_s"], "reference_beams_per_s": lab["reference_beams_per_s"],
                          "two_lookups_beams_per_s": lab["two_lookups_beams_per_s"],
                          "pool_beams_per_s": lab["pool_beams_per_s"],
                          "speedup": lab["speedup"], "load": os.getloadavg()[0], "maps": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
