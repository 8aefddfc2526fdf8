"""End-to-end recurrent PPO throughput (rollout + update) beside the rollout-only rate, same run.

    python benchmarks/ppo.py [--host-devices 2] [--num-envs 4096] [--num-steps 32] [--epochs 1]
                             [--minibatches 2] [--updates 5] [--repeats 3] [--variant K=V,K=V ...] [--json]

Trains on the generated 512x512 training maps (4 goals per map) under the strict protocol.
For the paper-size LSTM (1,256 weights) and one larger agent (LSTMCell(64)): the compile
time of a chunk of ``--updates`` PPO updates (``.lower().compile()``), then the median over
``--repeats`` runs of env steps per second end to end (every env step of the rollout and
its share of the update), beside the median rate of a rollout-only program of the same
steps (policy sampling + auto-resetting environment, no update) and their ratio.
``--host-devices N`` (read before jax is imported) splits the CPU into N devices.
``--variant critic_hidden=16,unroll=4`` (repeatable) measures the paper LSTM again with those
:class:`~jaxnav.training.ppo.PPOSettings` fields changed, in the same process after the baseline, each
beside its own rollout-only rate (``--profile DIR`` also writes a ``jax.profiler`` trace of one chunk).
With ``--json`` the last line is one JSON object (the paper LSTM's figures at top level, the variants
under ``variants``).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import statistics
import sys
import time
from pathlib import Path

import host_devices  # noqa: E402,F401  (--host-devices sets XLA_FLAGS: before jax is imported)

# isort: split

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from jaxnav.agents.config import ModelConfig  # noqa: E402
from jaxnav.agents.networks import param_count  # noqa: E402
from jaxnav.cli import positive_int  # noqa: E402
from jaxnav.errors import cli_main  # noqa: E402
from jaxnav.sim import gymnax_env
from jaxnav.sim.rules import Protocol  # noqa: E402
from jaxnav.training import ppo  # noqa: E402
from jaxnav.training.ppo_adapter import training_grids  # noqa: E402


def _block(tree):
    jax.tree_util.tree_map(lambda x: x.block_until_ready(), tree)
    return tree


def rollout_program(model, s, protocol, data, updates: int):
    """A jitted ``runner -> runner`` of ``updates`` rollouts (no update), split over the devices like training."""
    mesh = ppo.make_mesh(s.num_devices)

    def local(params, agents, carry, key):
        key = jax.random.fold_in(key, jax.lax.axis_index(ppo.AXIS))

        def one(state, k):
            agents, carry = state
            agents, carry, _, _, infos = ppo.rollout(model, s, protocol, data, params, agents, carry, k,
                                                     jnp.float32(s.max_distance), jnp.zeros(agents.slot.shape, bool))
            return (agents, carry), jnp.sum(infos.done)

        (agents, carry), done = jax.lax.scan(one, (agents, carry), jax.random.split(key, updates))
        return agents, carry, jax.lax.psum(jnp.sum(done), ppo.AXIS)

    sharded = jax.shard_map(local, mesh=mesh, in_specs=(P(), P(ppo.AXIS), P(ppo.AXIS), P()),
                            out_specs=(P(ppo.AXIS), P(ppo.AXIS), P()), check_vma=False)
    return jax.jit(lambda r: r._replace(**dict(zip(("agents", "carry"), sharded(r.params, r.agents, r.carry,
                                                                                   r.key)[:2]))))


def measure(model: ModelConfig, s: ppo.PPOSettings, data, updates: int, repeats: int, profile=None) -> dict:
    """Compile seconds, end-to-end and rollout-only env steps/s (medians) of one agent."""
    protocol = Protocol.strict()
    program = ppo.make_train(model, s, protocol, data)
    runner = _block(jax.jit(program.init)(jax.random.PRNGKey(0)))
    tic = time.perf_counter()
    train_chunk = jax.jit(functools.partial(ppo.run_updates, program), static_argnums=1).lower(runner, updates).compile()
    compile_s = time.perf_counter() - tic
    roll = rollout_program(model, s, protocol, data, updates)
    tic = time.perf_counter()
    roll = roll.lower(runner).compile()
    compile_roll = time.perf_counter() - tic
    steps = updates * s.num_envs * s.num_steps
    e2e, rollout_only = [], []
    state = runner
    for _ in range(repeats):
        tic = time.perf_counter()
        state, metrics = _block(train_chunk(state))
        e2e.append(steps / (time.perf_counter() - tic))
        tic = time.perf_counter()
        _block(roll(runner))
        rollout_only.append(steps / (time.perf_counter() - tic))
    if profile is not None:
        with jax.profiler.trace(str(profile)):
            _block(train_chunk(state))
    e, r = statistics.median(e2e), statistics.median(rollout_only)
    return {"model": model.key if model.hidden == 12 else f"lstm-{model.hidden}", "params": param_count(runner.params["actor"]),
            "env_steps_per_s": e, "rollout_steps_per_s": r, "ratio": e / r, "compile_s": compile_s,
            "rollout_compile_s": compile_roll, "steps_per_measure": steps,
            "last_success_rate": float(metrics.success_rate[-1])}


def parse_variant(text: str) -> dict:
    """``"critic_hidden=16,unroll=4"`` -> ``{"critic_hidden": 16, "unroll": 4}`` (typed as the PPOSettings field)."""
    types = {f.name: type(f.default) for f in dataclasses.fields(ppo.PPOSettings)}
    out = {}
    for part in (p for p in text.split(",") if p.strip()):
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or key not in types:
            raise argparse.ArgumentTypeError(f"--variant {text!r}: expected FIELD=VALUE,... of PPOSettings")
        out[key] = types[key](value.strip()) if types[key] is not bool else value.strip().lower() == "true"
    if not out:
        raise argparse.ArgumentTypeError(f"--variant {text!r}: empty")
    return out


def build_parser():
    """The benchmark's argument parser."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--host-devices", type=positive_int, help="split the CPU into N devices (before jax starts)")
    p.add_argument("--num-envs", type=positive_int, default=4096)
    p.add_argument("--num-steps", type=positive_int, default=32)
    p.add_argument("--epochs", type=positive_int, default=1)
    p.add_argument("--minibatches", type=positive_int, default=2)
    p.add_argument("--updates", type=positive_int, default=5)
    p.add_argument("--repeats", type=positive_int, default=3)
    p.add_argument("--larger-hidden", type=int, default=64, help="hidden cells of the larger LSTM (0: skip it)")
    p.add_argument("--variant", type=parse_variant, action="append", default=[], metavar="K=V,...",
                   help="also the paper LSTM with these PPOSettings fields changed (repeatable)")
    p.add_argument("--profile", type=Path, metavar="DIR", help="write a jax.profiler trace of one baseline chunk")
    p.add_argument("--json", action="store_true")
    return p


@cli_main
def main(argv=None) -> int:
    """Run the benchmark."""
    args = build_parser().parse_args(argv)
    devices = len(jax.local_devices())
    data = gymnax_env.build_params(training_grids(None), goals_per_map=4, starts_per_goal=512)
    s = ppo.PPOSettings(num_envs=args.num_envs, num_steps=args.num_steps, num_updates=1000,
                        update_epochs=args.epochs, num_minibatches=args.minibatches, num_devices=devices)
    models = [ModelConfig()] + ([ModelConfig(hidden=args.larger_hidden)] if args.larger_hidden else [])
    load_start = os.getloadavg()[0]
    rows = [measure(m, s, data, args.updates, args.repeats, profile=args.profile if i == 0 else None)
            for i, m in enumerate(models)]
    variants = []
    for changes in args.variant:
        row = measure(models[0], dataclasses.replace(s, **changes), data, args.updates, args.repeats)
        row["variant"] = ",".join(f"{k}={v}" for k, v in changes.items())
        row["vs_baseline"] = row["env_steps_per_s"] / rows[0]["env_steps_per_s"]
        variants.append(row)
    for row in rows + variants:
        label = f" [{row['variant']}: {row['vs_baseline']:.2f}x the baseline]" if "variant" in row else ""
        print(f"{row['model']:>8}{label} ({row['params']} weights): end to end {row['env_steps_per_s'] / 1e6:.3f} M env steps/s, "
              f"rollout only {row['rollout_steps_per_s'] / 1e6:.3f} M/s (ratio {row['ratio']:.2f}); "
              f"compile {row['compile_s']:.1f} s (+{row['rollout_compile_s']:.1f} s rollout-only)")
    print(f"{devices} device(s), {args.num_envs} envs x {args.num_steps} steps, {args.epochs} epoch(s) x "
          f"{args.minibatches} minibatches; load average {load_start:.1f} -> {os.getloadavg()[0]:.1f}")
    if args.json:
        head = rows[0]
        print(json.dumps({"env_steps_per_s": head["env_steps_per_s"], "rollout_steps_per_s": head["rollout_steps_per_s"],
                          "compile_s": head["compile_s"], "devices": devices, "ratio": head["ratio"],
                          "num_envs": args.num_envs, "num_steps": args.num_steps, "update_epochs": args.epochs,
                          "num_minibatches": args.minibatches, "load_average_1min": load_start,
                          "load_average_1min_end": os.getloadavg()[0], "agents": rows, "variants": variants}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
