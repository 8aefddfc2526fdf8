"""Speed of the batched JAX rollout against the sequential NumPy reference and a bare LSTM scan.

    python benchmarks/rollout.py [--folder ../shared/movingai/dao] [--scenarios 4096]
                                 [--steps 512] [--reference-sample 64] [--json]

Rolls out the paper's LSTM (LSTMCell(12) + Dense(8), 1,256 weights, random weights) on
``--scenarios`` problems spread over every map of ``--folder`` (generated 512x512 maps when
the folder is absent) for a ``--steps`` budget (absolute, so every agent that neither
reaches its goal nor collides runs the whole budget). Prints compile time apart from run
time (``.lower().compile()``), agent-steps per second (steps actually taken by agents still
running, summed), the same for the sequential NumPy reference on a sample of the same
scenarios, their ratio, the rate of a bare ``lax.scan`` of the same network on fixed inputs
(the ceiling of any simulator around it; once as XLA compiles it, which hoists the
input-only work out of the loop, once with that work kept in every step), the devices and
the peak resident memory. With ``--json`` the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import host_devices  # noqa: E402,F401  (--host-devices sets XLA_FLAGS: before jax is imported)

# isort: split

import jax
import jax.numpy as jnp
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from jax.sharding import NamedSharding  # noqa: E402
from jax.sharding import PartitionSpec as P

from jaxnav.agents.config import ModelConfig  # noqa: E402
from jaxnav.agents.networks import flax_policy, init_params, make_policy, param_count  # noqa: E402
from jaxnav.cli import positive_int  # noqa: E402
from jaxnav.errors import JaxnavError, cli_main  # noqa: E402
from jaxnav.maps.mapio import load_pair  # noqa: E402
from jaxnav.sim.bank import pack  # noqa: E402
from jaxnav.sim.policy import Policy  # noqa: E402
from jaxnav.sim.rollout import AXIS, CHUNK, SLOTS, lower_rollout, make_mesh  # noqa: E402
from jaxnav.sim.rules import Protocol  # noqa: E402
from jaxnav.sim.sensing import OBS_SIZE, range_maps  # noqa: E402
from jaxnav.testing.networks import numpy_policy  # noqa: E402
from jaxnav.testing.rollout import rollout_one  # noqa: E402


def default_folder() -> Path:
    root = Path(os.environ.get("JAXNAV_MOVINGAI", REPO.parent / "shared" / "movingai"))
    return root / "dao"


def load_problems(folder: Path, count: int, seed: int):
    """``count`` (grid, scenarios) problems spread evenly over every map of ``folder`` (or generated maps)."""
    rng = np.random.default_rng(seed)
    if folder.is_dir():
        from jaxnav.maps.mapio import find_scenario_files

        pairs = [load_pair(p) for p in find_scenario_files(folder)]
        source = str(folder)
    else:
        from jaxnav.maps.generators import MapSpec, generate_pair

        specs = [MapSpec("random", 25, i) for i in range(2)] + [MapSpec("maze", 4, i) for i in range(2)]
        pairs = [generate_pair(s, seed) for s in specs]
        source = f"generated ({', '.join(s.name for s in specs)}; {folder} not found)"
    if not pairs:
        raise JaxnavError(f"{folder}: no scenario files")
    if count < len(pairs):
        raise JaxnavError(f"{folder}: {count} scenarios cannot be spread over its {len(pairs)} maps (ask for more)")
    per_map = -(-count // len(pairs))
    chosen = []
    for grid, scen in pairs:
        take = rng.choice(len(scen), size=min(per_map, len(scen)), replace=False)
        chosen.append((grid, scen.take(np.sort(take))))
    total = sum(len(s) for _, s in chosen)
    while total > count:  # trim the largest sets until exactly ``count``
        i = max(range(len(chosen)), key=lambda j: len(chosen[j][1]))
        grid, scen = chosen[i]
        cut = min(len(scen) - 1, total - count)
        chosen[i] = (grid, scen.take(slice(0, len(scen) - cut)))
        total -= cut
    return chosen, source


def run_times(fn, repeats: int) -> list[float]:
    """The ``repeats`` wall times of ``fn()`` (each blocking on its result)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return times


def timed(fn, repeats: int) -> float:
    """The best of ``repeats`` wall times of ``fn()`` (blocking on its result)."""
    return min(run_times(fn, repeats))


class PreparedRollout(NamedTuple):
    """One compiled rollout, warmed up: ``run()`` runs it once more (device-resident result)."""

    run: Callable[[], Any]
    compile_s: float
    agent_steps: int  # steps taken by agents still running, summed (the same every run)
    outcomes: dict[str, int]  # success / collision / timeout counts


class RolloutTiming(NamedTuple):
    """One compiled rollout timed: compile seconds, the wall times of the runs after a warm-up, what they did."""

    compile_s: float
    times: list[float]  # seconds per run, ``repeats`` of them
    agent_steps: int
    outcomes: dict[str, int]


def prepare_rollout(policy: Policy, params, bank, batch, protocol: Protocol, **options) -> PreparedRollout:
    """``sim.rollout.lower_rollout`` of ``policy`` on ``batch`` compiled (timed apart) and run once (the warm-up).
    ``options``: lower_rollout's (``loop``, ``unroll``, ``chunk``, ``key``, ``devices``)."""
    t0 = time.perf_counter()
    compiled, call_args = lower_rollout(policy, params, bank, batch, protocol, **options)
    compile_s = time.perf_counter() - t0
    out = jax.block_until_ready(compiled(*call_args))  # first run: allocations
    n = len(batch)
    agent_steps = int(np.asarray(out["steps"])[:n].sum())
    outcomes = {k: int(np.asarray(out[k])[:n].sum()) for k in ("success", "collision", "timeout")}
    return PreparedRollout(lambda: compiled(*call_args), compile_s, agent_steps, outcomes)


def measure_rollout(policy: Policy, params, bank, batch, protocol: Protocol, repeats: int, **options) -> RolloutTiming:
    """:func:`prepare_rollout`, then ``repeats`` timed runs."""
    prepared = prepare_rollout(policy, params, bank, batch, protocol, **options)
    return RolloutTiming(prepared.compile_s, run_times(prepared.run, repeats), prepared.agent_steps,
                         prepared.outcomes)


def plausible_obs(rng: np.random.Generator, n: int) -> np.ndarray:
    """f32[n, 11] observations in the ranges the simulator produces (ranges, angle, distance, move)."""
    obs = np.empty((n, OBS_SIZE), np.float32)
    obs[:, :8] = rng.integers(0, 40, size=(n, 8)) * np.where(np.arange(8) % 2, np.sqrt(2), 1.0)
    obs[:, 8] = rng.uniform(-np.pi, np.pi, n)
    obs[:, 9] = rng.uniform(0, 300, n)
    obs[:, 10] = rng.integers(0, 8, n)
    return obs


def max_logit_difference(a: Policy, b: Policy, params, steps: int = 20) -> float:
    """The largest |logit| difference of two policies on the same plausible observations (inf if not finite)."""
    obs = jnp.asarray(plausible_obs(np.random.default_rng(1), steps))
    ca, cb, worst = a.init_carry(), b.init_carry(), 0.0
    for t in range(steps):
        key = jax.random.fold_in(jax.random.PRNGKey(0), t)  # both deterministic: the key is unused
        ca, la = a.apply(params, ca, obs[t], key)
        cb, lb = b.apply(params, cb, obs[t], key)
        gap = float(jnp.max(jnp.abs(la - lb)))
        worst = max(worst, gap if np.isfinite(gap) else float("inf"))
    return worst


def bare_lstm_rate(policy, params, n: int, steps: int, repeats: int, barrier: bool) -> float:
    """Agent-steps/s of a ``lax.scan`` of the policy alone on one fixed observation per agent
    (split over the devices like the rollout). Without ``barrier`` XLA hoists everything that
    depends on the fixed input alone (the input scaling and the input matmul) out of the loop;
    with it, the input passes an ``optimization_barrier`` each step, so every step pays the
    whole network."""
    obs = jnp.asarray(plausible_obs(np.random.default_rng(0), n))
    carry0 = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), policy.init_carry())
    apply = jax.vmap(policy.apply, in_axes=(None, 0, 0, None))
    key = jax.random.PRNGKey(0)  # the paper's LSTM is deterministic: the key is unused

    def run(params, carry, obs):
        def body(loop_carry, _):
            carry, x = loop_carry
            if barrier:
                x = jax.lax.optimization_barrier(x)
            carry, _ = apply(params, carry, x, key)
            return (carry, x), None

        (carry, _), _ = jax.lax.scan(body, (carry, obs), None, length=steps)
        return carry

    mesh = make_mesh()  # split over the devices like the rollout
    placed = NamedSharding(mesh, P(AXIS))
    program = jax.shard_map(run, mesh=mesh, in_specs=(P(), P(AXIS), P(AXIS)), out_specs=P(AXIS))
    carry0, obs = jax.device_put(carry0, placed), jax.device_put(obs, placed)
    compiled = jax.jit(program).lower(params, carry0, obs).compile()
    jax.block_until_ready(compiled(params, carry0, obs))
    return n * steps / timed(lambda: compiled(params, carry0, obs), repeats)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--folder", type=Path, default=default_folder(), help="Moving AI folder (default: shared dao)")
    p.add_argument("--scenarios", type=positive_int, default=4096)
    p.add_argument("--steps", type=positive_int, default=512, help="step budget of every scenario")
    p.add_argument("--reference-sample", type=positive_int, default=32, help="scenarios for the NumPy reference")
    p.add_argument("--repeats", type=positive_int, default=3, help="timed runs (best kept)")
    p.add_argument("--loop", choices=("while", "scan", "stream"), default="while")
    p.add_argument("--slots", type=positive_int, default=SLOTS, help="agents a device steps at once (loop=stream)")
    p.add_argument("--unroll", type=positive_int, default=1, help="scan unroll factor (loop=scan)")
    p.add_argument("--chunk", type=positive_int, default=CHUNK, help="most agents a device steps at once")
    p.add_argument("--policy", choices=("packed", "flax"), default="packed",
                   help="packed: jaxnav.agents.networks.make_policy (gates packed, the default everywhere); "
                        "flax: the same weights stepped through flax's LSTMCell (models.flax_policy)")
    p.add_argument("--host-devices", type=positive_int, default=None,
                   help="split the CPU into N XLA host devices (one thread each; e.g. the core count)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    t0 = time.perf_counter()
    pairs, source = load_problems(args.folder, args.scenarios, args.seed)
    steps0 = [np.zeros(len(s), np.int32) for _, s in pairs]  # the budget is absolute: A* steps unused
    bank, batch = pack(pairs, astar_steps=steps0)
    setup_s = time.perf_counter() - t0
    protocol = Protocol.strict(name="bench", budget_steps=args.steps)
    cfg = ModelConfig()
    params = init_params(cfg, jax.random.key(args.seed))
    policy = make_policy(cfg)
    logit_gap = max_logit_difference(policy, flax_policy(cfg), params)
    if not logit_gap <= 1e-4:
        raise JaxnavError(f"models.make_policy differs from the Flax module by {logit_gap:.2e} in the logits")
    if args.policy == "flax":
        policy = flax_policy(cfg)
    n = len(batch)

    timing = measure_rollout(policy, params, bank, batch, protocol, args.repeats, loop=args.loop, unroll=args.unroll,
                             chunk=args.chunk, slots=args.slots)
    compile_s, run_s, agent_steps, outcome = timing.compile_s, min(timing.times), timing.agent_steps, timing.outcomes
    rate = agent_steps / run_s

    # the sequential reference on a sample of the same scenarios, with precomputed NumPy range maps
    init_np, apply_np = numpy_policy(cfg, params)
    sample = np.linspace(0, n - 1, min(args.reference_sample, n)).astype(int)
    grids = {g.name: g for g, _ in pairs}
    maps = [grids[name].blocked for name in bank.names]
    ranges = {}
    ref_steps, ref_s = 0, 0.0
    for i in sample:
        m = int(batch.map_index[i])
        if m not in ranges:
            ranges[m] = range_maps(maps[m])
        t1 = time.perf_counter()
        ep = rollout_one(init_np, apply_np, maps[m], batch.start[i], batch.goal[i], 0, protocol, ranges=ranges[m])
        ref_s += time.perf_counter() - t1
        ref_steps += ep.steps
    ref_rate = ref_steps / ref_s

    bare_rate = bare_lstm_rate(policy, params, n, args.steps, args.repeats, barrier=False)
    bare_full_rate = bare_lstm_rate(policy, params, n, args.steps, args.repeats, barrier=True)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    devices = jax.local_devices()
    result = {
        "agent_steps_per_s": rate,
        "reference_steps_per_s": ref_rate,
        "speedup": rate / ref_rate,
        "compile_s": compile_s,
        "run_s": run_s,
        "peak_rss_mb": peak_mb,
        "devices": len(devices),
        "device_kind": devices[0].device_kind,
        "bare_lstm_steps_per_s": bare_rate,
        "fraction_of_bare_lstm": rate / bare_rate,
        "bare_lstm_unhoisted_steps_per_s": bare_full_rate,
        "fraction_of_bare_lstm_unhoisted": rate / bare_full_rate,
        "policy": policy.name,
        "policy_logit_gap": logit_gap,
        "scenarios": n,
        "maps": bank.num_maps,
        "bank_cells": bank.total_cells,
        "bank_mb": bank.nbytes() / 2**20,
        "budget_steps": args.steps,
        "agent_steps": agent_steps,
        "loop": args.loop,
        "slots": args.slots if args.loop == "stream" else None,
        "unroll": args.unroll,
        "chunk": args.chunk,
        "load_average_1min": os.getloadavg()[0],
        "outcomes": outcome,
        "reference_sample": len(sample),
        "reference_steps": ref_steps,
        "setup_s": setup_s,
        "params": param_count(params),
        "source": source,
        "jax": jax.__version__,
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
    }
    print(f"source            {source}")
    print(f"scenarios         {n} on {bank.num_maps} maps ({bank.total_cells:,} cells, bank {result['bank_mb']:.0f} MiB)")
    print(f"network           LSTMCell(12) + Dense(8), {result['params']} weights, random ({policy.name})")
    slots = f", slots={args.slots}" if args.loop == "stream" else ""
    print(f"budget            {args.steps} steps, loop={args.loop}{slots}, unroll={args.unroll}, chunk={args.chunk}")
    print(f"devices           {len(devices)} x {devices[0].device_kind} ({os.cpu_count()} CPU cores, "
          f"load average {os.getloadavg()[0]:.1f})")
    print(f"compile           {compile_s:.2f} s")
    print(f"run               {run_s:.3f} s for {agent_steps:,} agent-steps (best of {args.repeats})")
    print(f"batched JAX       {rate / 1e6:.2f} M agent-steps/s")
    print(f"NumPy reference   {ref_rate / 1e3:.2f} k agent-steps/s ({len(sample)} scenarios, {ref_steps} steps)")
    print(f"speedup           {rate / ref_rate:.0f}x")
    print(f"bare LSTM scan    {bare_rate / 1e6:.2f} M agent-steps/s on fixed inputs, input matmul hoisted by XLA "
          f"(rollout = {rate / bare_rate:.0%} of it)")
    print(f"                  {bare_full_rate / 1e6:.2f} M agent-steps/s on fixed inputs behind a barrier, "
          f"nothing hoisted (rollout = {rate / bare_full_rate:.0%} of it)")
    print(f"outcomes          {outcome}")
    print(f"peak RSS          {peak_mb:.0f} MiB")
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
