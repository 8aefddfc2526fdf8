"""Speed and state size of the memory agent (issue 10, lever 4) beside the plain LSTM, in one process.

    python benchmarks/memory.py [--folder ../shared/movingai/dao] [--scenarios 4096] [--steps 512]
                                [--hidden 64] [--grid 32] [--crop 7] [--radius 5] [--json]

Rolls out two agents with random weights on the same ``--scenarios`` problems (spread over every map of
``--folder``; generated maps when it is absent) for an absolute ``--steps`` budget: the ``lstm`` of ``--hidden``
cells with best-dagger.yaml's extra inputs, and the ``memory-lstm`` of the same size with the map memory
(``jaxnav.agents.memory``). Prints per agent the compile time apart from the run (``.lower().compile()``), the
median of ``--repeats`` runs, agent-steps per second, the weights and the carry bytes per agent (the memory grid
is state, not weights). With ``--json`` the last line is one JSON object.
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

import jax
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rollout import default_folder, load_problems  # noqa: E402

from jaxnav.agents.config import ModelConfig  # noqa: E402
from jaxnav.agents.memory import MemoryConfig  # noqa: E402
from jaxnav.agents.networks import init_params, make_policy, param_count  # noqa: E402
from jaxnav.cli import positive_int  # noqa: E402
from jaxnav.errors import cli_main  # noqa: E402
from jaxnav.sim.bank import pack  # noqa: E402
from jaxnav.sim.rollout import lower_rollout  # noqa: E402
from jaxnav.sim.rules import Protocol  # noqa: E402

EXTRA = ("goal-sincos", "goal-rel-prev", "distance-bounded")


def carry_bytes(policy) -> int:
    """Bytes of one agent's carry."""
    return int(sum(np.asarray(x).nbytes for x in jax.tree_util.tree_leaves(policy.init_carry())))


def measure(cfg: ModelConfig, bank, batch, protocol, repeats: int, seed: int) -> dict:
    """Compile time, median run time and agent-steps/s of one model on the batch."""
    params = init_params(cfg, jax.random.key(seed))
    policy = make_policy(cfg)
    t0 = time.perf_counter()
    compiled, args = lower_rollout(policy, params, bank, batch, protocol)
    compile_s = time.perf_counter() - t0
    out = jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(repeats):
        t1 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t1)
    run_s = statistics.median(times)
    steps = int(np.asarray(out["steps"])[: len(batch)].sum())
    return {"kind": cfg.kind, "weights": param_count(params), "carry_bytes_per_agent": carry_bytes(policy),
            "compile_s": compile_s, "run_s": run_s, "agent_steps": steps, "agent_steps_per_s": steps / run_s}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--folder", type=Path, default=default_folder(), help="Moving AI folder (default: shared dao)")
    p.add_argument("--scenarios", type=positive_int, default=4096)
    p.add_argument("--steps", type=positive_int, default=512, help="step budget of every scenario")
    p.add_argument("--hidden", type=positive_int, default=64)
    p.add_argument("--grid", type=positive_int, default=32)
    p.add_argument("--crop", type=positive_int, default=7)
    p.add_argument("--radius", type=positive_int, default=5)
    p.add_argument("--repeats", type=positive_int, default=3, help="timed runs (median kept)")
    p.add_argument("--host-devices", type=positive_int, default=None,
                   help="split the CPU into this many XLA devices (set before jax is imported)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    pairs, source = load_problems(args.folder, args.scenarios, args.seed)
    bank, batch = pack(pairs, astar_steps=[np.zeros(len(s), np.int32) for _, s in pairs])
    protocol = Protocol.strict(name="bench", budget_steps=args.steps)
    memory = MemoryConfig(grid=args.grid, crop=args.crop, radius=args.radius)
    configs = [ModelConfig(kind="lstm", hidden=args.hidden, extra_inputs=EXTRA),
               ModelConfig(kind="memory-lstm", hidden=args.hidden, extra_inputs=EXTRA, memory=memory)]
    rows = [measure(cfg, bank, batch, protocol, args.repeats, args.seed) for cfg in configs]
    devices = jax.local_devices()
    print(f"source      {source}")
    print(f"scenarios   {len(batch)} on {bank.num_maps} maps, budget {args.steps} steps; {len(devices)} x "
          f"{devices[0].device_kind}, load average {os.getloadavg()[0]:.1f}")
    print(f"memory      grid {args.grid}, crop {args.crop}, radius {args.radius}")
    for r in rows:
        print(f"{r['kind']:<12} {r['weights']:>7,} weights, carry {r['carry_bytes_per_agent']:>6,} B/agent, "
              f"compile {r['compile_s']:.2f} s, run {r['run_s']:.3f} s (median of {args.repeats}), "
              f"{r['agent_steps_per_s'] / 1e6:.3f} M agent-steps/s")
    ratio = rows[1]["agent_steps_per_s"] / rows[0]["agent_steps_per_s"]
    print(f"memory / plain speed: {ratio:.2f}")
    if args.json:
        print(json.dumps({"rows": rows, "memory_over_plain": ratio, "scenarios": len(batch), "steps": args.steps,
                          "grid": args.grid, "crop": args.crop, "radius": args.radius, "source": source,
                          "devices": len(devices), "device_kind": devices[0].device_kind,
                          "load_average_1min": os.getloadavg()[0]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
