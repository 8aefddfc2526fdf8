"""Throughput of the environment (``jaxnav.make``'s ``NavEnv``) beside the rollout, measured in the same process.

    python benchmarks/env.py [--folder ../shared/movingai/dao] [--envs 4096] [--steps 512]
                             [--actions legal|all|both] [--repeats 5] [--host-devices N] [--ablations] [--json]

The env: one ``jax.jit`` program of a ``lax.scan`` over ``--steps`` steps of ``jax.vmap(env.step)`` over
``--envs`` environments (auto-resetting inside ``step``), each taking a random integer move drawn inside the
scan from its own key (:func:`step_keys`: ``fold_in(fold_in(key, env), 2t)`` is the step's key, the first word
of ``fold_in(.., 2t + 1)`` the action's 32 bits): ``legal`` = uniform among the legal moves of the previous step's ``info["action_mask"]``, ``all`` = uniform
over the 8 moves (an illegal one leaves the agent in place and costs the step under ``strict``). Every
output of ``step`` is consumed (a running sum of the observations, the final observations, the rewards and
the episode ends), so XLA drops none of the work. The envs are split over the local devices on a 1-D mesh
(``shard_map``) and each device's slice runs in chunks of at most ``--chunk`` envs (``lax.map``), the way
``jaxnav.sim.rollout`` does. Env steps/s = envs x steps / run time: every env steps every step.

The rollout, in the same run, on the same maps and devices (``benchmarks/rollout.py``'s ``measure_rollout``):
``--envs`` scenarios of those maps through ``jaxnav.sim.rollout`` with a ``--steps`` budget, (1) the paper's
LSTM with random weights (``benchmarks/rollout.py``'s figure) and (2) a random-action policy whose logits are
uniform noise from its per-agent per-step key, so the masked argmax is a uniform legal move: like for like with
the env's ``legal`` rule. Agent-steps/s = steps taken by agents still running / run time.

Printed ratio: env steps/s / rollout agent-steps/s, for each env rule and rollout policy (the issue's goal: at
least 0.9 against the LSTM rollout); the ratio of the medians and the median of each round's ratio.

``--ablations`` also times ``env.step`` rebuilt from :mod:`jaxnav.sim.gymnax_env`'s pieces (checked bitwise equal
to ``env.step``; an error otherwise) with one part removed or cheapened at a time (:data:`ABLATIONS`): where the
step's time goes; and ``env.step`` itself with the benchmark's keys made by ``jax.random.fold_in`` instead of
:mod:`jaxnav.sim.threefry` (the same keys, checked equal): what the harness's own randomness costs.

Compile time (``.lower().compile()``) is apart from run time; after one warm-up run each, the ``--repeats`` timed
runs of all programs are interleaved round-robin (every program sees the same spells of a shared machine's load),
and each figure is the median. Prints the devices, the machine and the 1-minute load average before and after;
with ``--json`` the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import NamedTuple

import host_devices  # noqa: F401  (--host-devices sets XLA_FLAGS: before jax is imported)

# isort: split

import jax
import jax.numpy as jnp
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from jax.sharding import NamedSharding  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402
from rollout import default_folder, load_problems, prepare_rollout, run_times  # noqa: E402

import jaxnav  # noqa: E402
from jaxnav.agents.config import ModelConfig  # noqa: E402
from jaxnav.agents.networks import init_params, make_policy  # noqa: E402
from jaxnav.cli import positive_int  # noqa: E402
from jaxnav.errors import JaxnavError, cli_main  # noqa: E402
from jaxnav.moves import NUM_MOVES  # noqa: E402
from jaxnav.sim import gymnax_env as E  # noqa: E402
from jaxnav.sim import threefry  # noqa: E402
from jaxnav.sim.bank import pack  # noqa: E402
from jaxnav.sim.gymnax_env import observe_episode  # noqa: E402
from jaxnav.sim.policy import Policy  # noqa: E402
from jaxnav.sim.rollout import AXIS, CHUNK, agent_keys, make_mesh  # noqa: E402
from jaxnav.sim.rules import Protocol, legal_moves, observe_state  # noqa: E402

ACTION_RULES = ("legal", "all")


# ---------------------------------------------------------------------------- the random actions


def random_action(bits, mask, rule: str):
    """i32[]: a random move of one env from 32 random ``bits`` (u32[]): uniform among the ``True`` moves of ``mask``
    (bool[8]; move 0 when none is) under ``legal`` (the ``bits % count``-th legal move), uniform over the 8 moves
    under ``all`` (the low 3 bits)."""
    if rule == "all":
        return (bits & jnp.uint32(NUM_MOVES - 1)).astype(jnp.int32)
    count = jnp.sum(mask.astype(jnp.uint32))
    k = (bits % jnp.maximum(count, jnp.uint32(1))).astype(jnp.int32)  # the k-th legal move (0-based)
    rank = jnp.cumsum(mask.astype(jnp.int32)) - 1
    return jnp.argmax(mask & (rank == k)).astype(jnp.int32)


def step_keys(env_key, t):
    """``(action bits u32[], step key u32[2])`` of one env (``env_key`` u32[2]) at step ``t`` (i32[]): the step's key
    is ``fold_in(env_key, 2t)``, the action's 32 bits the first word of ``fold_in(env_key, 2t + 1)`` (independent:
    a key's words are random words, as ``split`` makes them), with :mod:`jaxnav.sim.threefry`'s unrolled hash (the
    same bits as ``jax.random.fold_in``). Cheap on purpose: the figure is the env's, not the random number
    generator's (``split`` and ``uniform`` on CPU cost a third of a step)."""
    t = jnp.asarray(t, jnp.uint32)
    step_key = threefry.fold_in(env_key, 2 * t)
    return threefry.fold_in(env_key, 2 * t + 1)[0], step_key


def _random_logits(params, carry, obs, key):
    """A :class:`Policy` ``apply``: uniform noise f32[8] from the key (its masked argmax: a uniform legal move)."""
    del params, obs
    return carry, jax.random.uniform(key, (NUM_MOVES,))


RANDOM_POLICY = Policy(name="random-logits", init_carry=lambda: (), apply=_random_logits)


# ---------------------------------------------------------------------------- the env program


class Totals(NamedTuple):
    """What a run of the env program sums per env (every output of ``step`` goes into one of these)."""

    reward: jnp.ndarray  # f32[N]: rewards
    episodes: jnp.ndarray  # i32[N]: episodes ended (terminated or truncated)
    successes: jnp.ndarray  # i32[N]
    checksum: jnp.ndarray  # f32[N]: sum of every observation and final observation (keeps them alive)


def jax_step_keys(env_key, t):
    """:func:`step_keys` with ``jax.random.fold_in`` (its rolled threefry loop on CPU): the same keys and bits."""
    t = jnp.asarray(t, jnp.uint32)
    return jax.random.fold_in(env_key, 2 * t + 1)[0], jax.random.fold_in(env_key, 2 * t)


def env_chunk(env, steps: int, rule: str, step_fn, params, chunk, keys_fn=step_keys):
    """``(state, mask, totals)`` after ``steps`` steps of ``vmap(env.step)`` from ``chunk = (keys u32[N, 2], state,
    mask bool[N, 8])``, each env taking :func:`random_action` of its mask. ``step_fn``: None (``env.step``) or a
    variant of it from :func:`ablated_step` (which also receives the mask)."""
    keys, state, mask = chunk
    if step_fn is None:
        env_step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

        def step(key, state, action, params, mask):
            del mask  # env.step finds the legal moves itself
            return env_step(key, state, action, params)
    else:
        step = jax.vmap(step_fn, in_axes=(0, 0, 0, None, 0))
    pick = jax.vmap(functools.partial(random_action, rule=rule))
    n = keys.shape[0]
    zeros = Totals(jnp.zeros(n, jnp.float32), jnp.zeros(n, jnp.int32), jnp.zeros(n, jnp.int32),
                   jnp.zeros(n, jnp.float32))

    def body(carry, t):
        state, mask, totals = carry
        action_bits, step_key = jax.vmap(keys_fn, in_axes=(0, None))(keys, t)
        obs, state, reward, terminated, truncated, info = step(step_key, state, pick(action_bits, mask), params, mask)
        ended = terminated | truncated
        seen = jnp.sum(obs, axis=-1) + jnp.sum(info["final_observation"], axis=-1)
        totals = Totals(totals.reward + reward, totals.episodes + ended.astype(jnp.int32),
                        totals.successes + info["success"].astype(jnp.int32), totals.checksum + seen)
        return (state, info["action_mask"], totals), None

    (state, mask, totals), _ = jax.lax.scan(body, (state, mask, zeros), jnp.arange(steps, dtype=jnp.int32))
    return state, mask, totals


def _env_shard(env, steps, rule, step_fn, keys_fn, chunks, params, keys, state, mask):
    """One device's slice: ``chunks`` equal chunks one after another (``lax.map``), like the rollout's."""
    run = functools.partial(env_chunk, env, steps, rule, step_fn, params, keys_fn=keys_fn)
    if chunks == 1:
        return run((keys, state, mask))
    split = jax.tree_util.tree_map(lambda a: a.reshape((chunks, -1) + a.shape[1:]), (keys, state, mask))
    out = jax.lax.map(run, split)
    return jax.tree_util.tree_map(lambda a: a.reshape((-1,) + a.shape[2:]), out)


def initial_envs(env, params, n: int, seed: int):
    """``(keys u32[n, 2], state, mask bool[n, 8])``: ``n`` envs reset with their own keys (host-side setup)."""
    base, rows = jax.random.PRNGKey(seed), jnp.arange(n, dtype=jnp.int32)
    keys, reset_keys = agent_keys(jax.random.fold_in(base, 0), rows), agent_keys(jax.random.fold_in(base, 1), rows)
    _, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(reset_keys, params)
    _, mask = jax.jit(jax.vmap(observe_episode, in_axes=(None, None, 0)), static_argnums=1)(
        params, env.protocol, state)
    return keys, state, mask


def lower_env(env, params, n: int, steps: int, rule: str, seed: int = 0, chunk: int = CHUNK, devices=None,
              step_fn=None, keys_fn=step_keys):
    """``(compiled, args, compile_s)``: the env program over ``n`` envs (``n`` a multiple of the device count) for
    ``steps`` steps under ``rule``, compiled ahead of time; ``compiled(*args)`` returns ``(state, mask, totals)``.
    ``step_fn``: None (``env.step``) or an :func:`ablated_step`."""
    if rule not in ACTION_RULES:
        raise ValueError(f"rule {rule!r} is not one of {', '.join(ACTION_RULES)}")
    mesh = make_mesh(devices)
    if n % mesh.size:
        raise ValueError(f"{n} envs do not split evenly over {mesh.size} devices")
    per_device = n // mesh.size
    chunks = max(1, -(-per_device // int(chunk)))
    while per_device % chunks:  # equal chunks
        chunks += 1
    sharded, replicated = NamedSharding(mesh, P(AXIS)), NamedSharding(mesh, P())
    args = (jax.device_put(params, replicated), *jax.device_put(initial_envs(env, params, n, seed), sharded))
    shard = functools.partial(_env_shard, env, steps, rule, step_fn, keys_fn, chunks)
    program = jax.jit(jax.shard_map(shard, mesh=mesh, in_specs=(P(), P(AXIS), P(AXIS), P(AXIS)),
                                    out_specs=P(AXIS), check_vma=False))
    t0 = time.perf_counter()
    compiled = program.lower(*args).compile()
    return compiled, args, time.perf_counter() - t0


def prepare_env(env, params, n: int, steps: int, rule: str, seed: int = 0, chunk: int = CHUNK, step_fn=None,
                keys_fn=step_keys):
    """``(run, row, out)``: the env program compiled (timed apart) and run once (the warm-up); ``run()`` runs it
    again; ``row`` says what it is and what the envs did; ``out`` is its output ``(state, mask, totals)``."""
    compiled, args, compile_s = lower_env(env, params, n, steps, rule, seed, chunk, step_fn=step_fn, keys_fn=keys_fn)
    out = jax.block_until_ready(compiled(*args))  # first run: allocations
    totals = out[2]
    row = {"rule": rule, "compile_s": compile_s, "work": n * steps, "episodes": int(np.asarray(totals.episodes).sum()),
           "successes": int(np.asarray(totals.successes).sum()), "reward_mean": float(np.asarray(totals.reward).mean()),
           "checksum_finite": bool(np.isfinite(np.asarray(totals.checksum)).all())}
    return (lambda: compiled(*args)), row, out


def time_interleaved(runs: list, repeats: int) -> list[list[float]]:
    """Per run, ``repeats`` wall times, taken round-robin (run 0, 1, ..., then again) so that every program sees
    the same spells of a shared machine's load."""
    times = [[] for _ in runs]
    for _ in range(repeats):
        for i, run in enumerate(runs):
            times[i].extend(run_times(run, 1))
    return times


# ---------------------------------------------------------------------------- profiling: env.step with parts changed


ABLATIONS = {  # name -> the parts of env.step changed (see ablated_step)
    "as env.step (rebuilt; checked equal)": {},
    "legal mask recomputed from the bank (not carried)": {"recompute_mask": True},
    "reset: jax.random.randint draw (a split and two draws)": {"draw": "randint"},
    "reset: the same draw by jaxnav.sim.threefry (unrolled)": {"draw": "unrolled"},
    "reset: no draw (fixed problem)": {"draw": "fixed"},
    "no auto-reset": {"no_reset": True},
    "no reward (no distance-field gathers)": {"no_reward": True},
}


def ablated_step(env, flags: dict):
    """``step(key, state, action, params, mask)``: ``env.step`` rebuilt from :mod:`jaxnav.sim.gymnax_env`'s pieces
    (same order, same arithmetic) with the parts named in ``flags`` removed or replaced; ``flags = {}`` gives
    env.step's outputs exactly (checked by ``--ablations``). Only ``info``'s action_mask, final_observation and
    success are returned. ``mask``: the legal moves of ``state`` as the previous step reported them."""
    protocol, settings = env.protocol, env.rewards

    def step(key, state, action, params, mask):
        key = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
        legal = legal_moves(params.bank, state.env, protocol) if flags.get("recompute_mask") else state.legal
        inside = (action >= 0) & (action < NUM_MOVES)
        action, legal = jnp.clip(action, 0, NUM_MOVES - 1), legal & inside
        if flags.get("no_reward"):
            moved = E.transition(state.env, action, legal, protocol)
            obs_moved = observe_state(params.bank, moved, protocol.range_cap)
            stepped = state.replace(env=moved, legal=legal_moves(params.bank, moved, protocol, obs_moved), obs=obs_moved)
            reward, success, collision, done = jnp.float32(0), moved.success, moved.collision, moved.done
        else:
            stepped, report = E.advance(params, protocol, settings, state, action, legal)
            reward, success, collision, done = report.reward, report.success, report.collision, report.done
        final, final_mask = E.observe_episode(params, protocol, stepped)  # also the next obs of a running env
        if flags.get("no_reset"):
            new, obs, new_mask = stepped, final, final_mask
        else:
            if flags.get("draw") == "fixed":
                index = jnp.zeros((), jnp.int32)
            elif flags.get("draw") == "unrolled":
                count = jnp.searchsorted(params.pool.distance, params.max_distance, side="right")
                bits = threefry.bits32(key)
                index = (bits % jnp.maximum(count, 1).astype(jnp.uint32)).astype(jnp.int32)
            elif flags.get("draw") == "randint":
                count = jnp.searchsorted(params.pool.distance, params.max_distance, side="right")
                index = jax.random.randint(key, (), 0, jnp.maximum(count, 1)).astype(jnp.int32)
            else:
                index = E.draw_problem(params.pool, key, params.max_distance)
            new = E.restart_done(stepped, E.start_episode(params, protocol, settings, index))
            obs, new_mask = E.observe_episode(params, protocol, new)
        terminated = success | collision
        info = {"action_mask": new_mask, "final_observation": final, "success": success}
        return obs, new, reward, terminated, done & ~terminated, info

    return step


def same_run(a, b) -> bool:
    """Whether two env program outputs ``(state, mask, totals)`` are bitwise equal."""
    return all(np.array_equal(np.asarray(x), np.asarray(y))
               for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True))


# ---------------------------------------------------------------------------- the command


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--folder", type=Path, default=default_folder(), help="Moving AI folder (default: shared dao)")
    p.add_argument("--envs", type=positive_int, default=4096, help="environments (and rollout scenarios)")
    p.add_argument("--steps", type=positive_int, default=512, help="env steps (and the rollout's step budget)")
    p.add_argument("--actions", choices=(*ACTION_RULES, "both"), default="both",
                   help="legal: uniform among the legal moves (info['action_mask']); all: uniform over 8")
    p.add_argument("--goals-per-map", type=positive_int, default=8, help="jaxnav.make's goals_per_map")
    p.add_argument("--repeats", type=positive_int, default=5, help="timed runs (median kept)")
    p.add_argument("--chunk", type=positive_int, default=CHUNK, help="most envs a device steps at once")
    p.add_argument("--no-rollout", action="store_true", help="the env only (no rollout rows, no ratios)")
    p.add_argument("--ablations", action="store_true",
                   help="also time env.step with one part changed at a time (legal actions; see ABLATIONS)")
    p.add_argument("--host-devices", type=positive_int, default=None,
                   help="split the CPU into N XLA host devices (one thread each; e.g. the core count)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    pairs, source = load_problems(args.folder, args.envs, args.seed)
    protocol = Protocol.strict(name="bench", budget_steps=args.steps)
    env, params = jaxnav.make(maps=[grid for grid, _ in pairs], protocol=protocol,
                              goals_per_map=args.goals_per_map, seed=args.seed)
    setup_s = time.perf_counter() - t0
    devices = jax.local_devices()
    n = -(-args.envs // len(devices)) * len(devices)
    rules = ACTION_RULES if args.actions == "both" else (args.actions,)
    rows, runs = [], []  # every program: its row (what it is, the work of one run) and its run()
    outs = {}
    for rule in rules:
        run, row, outs[rule] = prepare_env(env, params, n, args.steps, rule, args.seed, args.chunk)
        rows.append({"kind": "env", "name": f"env, {rule} actions", **row})
        runs.append(run)
    if args.ablations:
        for name, flags in ABLATIONS.items():
            run, row, out = prepare_env(env, params, n, args.steps, "legal", args.seed, args.chunk,
                                        step_fn=ablated_step(env, flags))
            if not flags and "legal" in outs and not same_run(out, outs["legal"]):
                raise JaxnavError("the rebuilt step (ablated_step with no change) differs from env.step")
            rows.append({"kind": "ablation", "name": name, **row})
            runs.append(run)
        run, row, out = prepare_env(env, params, n, args.steps, "legal", args.seed, args.chunk, keys_fn=jax_step_keys)
        if "legal" in outs and not same_run(out, outs["legal"]):
            raise JaxnavError("the benchmark's keys by jax.random.fold_in differ from jaxnav.sim.threefry's")
        rows.append({"kind": "ablation", "name": "env.step; the benchmark's keys by jax.random.fold_in", **row})
        runs.append(run)
    if not args.no_rollout:
        steps0 = [np.zeros(len(s), np.int32) for _, s in pairs]  # the budget is absolute: A* steps unused
        bank, batch = pack(pairs, astar_steps=steps0)
        cfg = ModelConfig()
        lstm = (make_policy(cfg), init_params(cfg, jax.random.key(args.seed)))
        for name, (policy, weights) in (("paper LSTM, random weights", lstm), ("random logits", (RANDOM_POLICY, {}))):
            prepared = prepare_rollout(policy, weights, bank, batch, protocol, chunk=args.chunk,
                                       key=jax.random.PRNGKey(args.seed))
            rows.append({"kind": "rollout", "name": f"rollout, {name}", "compile_s": prepared.compile_s,
                         "work": prepared.agent_steps, "outcomes": prepared.outcomes})
            runs.append(prepared.run)
    for row, times in zip(rows, time_interleaved(runs, args.repeats), strict=True):
        row.update(times=times, run_s=statistics.median(times), per_s=row["work"] / statistics.median(times))
    ratios = {}  # env / rollout per agent-step: of the medians, and the median of the same round's ratios
    for e in (r for r in rows if r["kind"] == "env"):
        for r in (r for r in rows if r["kind"] == "rollout"):
            paired = [(e["work"] / te) / (r["work"] / tr) for te, tr in zip(e["times"], r["times"], strict=True)]
            ratios[f"{e['name']} / {r['name']}"] = {"of_medians": e["per_s"] / r["per_s"],
                                                    "median_paired": statistics.median(paired)}
    load_after = os.getloadavg()[0]

    result = {
        "rows": rows, "ratios": ratios, "num_envs": n, "steps": args.steps,
        "chunk": args.chunk, "goals_per_map": args.goals_per_map, "maps": len(pairs),
        "pool": int(params.pool.map_index.shape[0]), "field_mb": params.field_nbytes() / 2**20,
        "protocol": "strict, budget_steps = --steps", "repeats": args.repeats, "setup_s": setup_s,
        "devices": len(devices), "device_kind": devices[0].device_kind, "source": source,
        "load_average_1min_before": load_before, "load_average_1min_after": load_after,
        "jax": jax.__version__, "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
    }
    print(f"source            {source}")
    print(f"env               {n} envs x {args.steps} steps on {len(pairs)} maps, pool {result['pool']} problems, "
          f"{args.goals_per_map} goal fields per map ({result['field_mb']:.0f} MiB), chunk {args.chunk}")
    print(f"devices           {len(devices)} x {devices[0].device_kind} ({os.cpu_count()} CPU cores, "
          f"{result['machine']}, jax {jax.__version__})")
    print(f"load average      {load_before:.1f} before, {load_after:.1f} after (1 min)")
    print(f"timing            median of {args.repeats} runs each, programs interleaved round-robin")
    for r in rows:
        unit = "agent-steps/s" if r["kind"] == "rollout" else "env-steps/s"
        extra = (f"{r['work']:,} agent-steps, {r['outcomes']}" if r["kind"] == "rollout"
                 else f"{r['episodes']} episodes ended")
        print(f"{r['kind']:9} {r['per_s'] / 1e6:6.2f} M {unit:13} run {r['run_s']:.3f} s, compile {r['compile_s']:.2f} s"
              f"  {r['name']} ({extra})")
    for name, ratio in ratios.items():
        print(f"ratio     {ratio['of_medians']:.3f} per agent-step (median of paired rounds {ratio['median_paired']:.3f})"
              f"  {name}")
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
