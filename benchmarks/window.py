"""Speed of the knowledge window plus its field sweeps, and the success of its greedy planner beside D* Lite.

    python benchmarks/window.py [--agents 2048] [--steps 16] [--sizes 32,64] [--sweeps 1,2,4] [--repeats 5]
                                [--success] [--maps 10] [--problems 20] [--success-configs 64:4:all,...]
                                [--split all|dev|test] [--json]

Speed: ``--agents`` agents each walk ``--steps`` random legal moves on one Moving AI map (the first map of
``$JAXNAV_MOVINGAI/dao``, else a generated one); one jitted ``lax.scan`` of ``vmap(field.step)`` (window update +
K sweeps) over those observations is compiled apart (``.lower().compile()``) and run ``--repeats`` times; the
median gives agent-steps/s for every window size M and sweep count K. The same run times the paper's LSTM
(LSTMCell(12) + Dense(8), random weights) stepped by the same scan on the same observations: the baseline.

``--success``: the greedy policy "take field_move" (:func:`jaxnav.agents.field.field_policy`) through
:func:`jaxnav.sim.rollout.rollout` on ``--problems`` problems on each of ``--maps`` maps of each family
(dao, maze, random; the evaluation's own sampling, strict, L <= 300, 2x the A* steps), beside the host
``dstar-lite`` on the same problems; ``--split dev|test`` first keeps one part of the evaluation's dev / test
split of each family's maps (:func:`jaxnav.evaluation.problems.split_of`; default ``all``). With ``--json``
the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from jaxnav.agents import field as F  # noqa: E402
from jaxnav.agents import window as W  # noqa: E402
from jaxnav.agents.config import ModelConfig  # noqa: E402
from jaxnav.agents.networks import init_params, make_policy  # noqa: E402
from jaxnav.errors import ConfigError, cli_main  # noqa: E402
from jaxnav.evaluation.problems import SPLITS  # noqa: E402
from jaxnav.moves import DCOL, DROW  # noqa: E402
from jaxnav.sim.sensing import range_maps  # noqa: E402


def movingai_root() -> Path:
    return Path(os.environ.get("JAXNAV_MOVINGAI", REPO.parent / "shared" / "movingai"))


def walk_observations(blocked: np.ndarray, agents: int, steps: int, seed: int) -> np.ndarray:
    """f32[T, B, 11]: raw observations of ``agents`` random walks of legal moves (goal: a random free cell)."""
    rng = np.random.default_rng(seed)
    ranges = range_maps(blocked)
    free = np.argwhere(~blocked)
    pos = free[rng.integers(len(free), size=agents)]
    goal = free[rng.integers(len(free), size=agents)]
    out = np.empty((steps, agents, 11), np.float32)
    for t in range(steps):
        r = ranges[:, pos[:, 0], pos[:, 1]].T  # [B, 8]
        delta = (goal - pos).astype(np.float32)
        out[t, :, :8] = r
        out[t, :, 8] = np.arctan2(delta[:, 0], delta[:, 1])
        out[t, :, 9] = np.sqrt(delta[:, 0] ** 2 + delta[:, 1] ** 2)
        out[t, :, 10] = 0
        choice = np.argmax((r > 0) * rng.random(r.shape), axis=1)  # a random legal move (all stuck: stay)
        ok = r[np.arange(agents), choice] > 0
        pos = pos + np.where(ok[:, None], np.stack([DROW[choice], DCOL[choice]], 1), 0)
    return out


def time_scan(step_one, init_one, obs: np.ndarray, repeats: int) -> tuple[float, float]:
    """``(compile s, median run s)`` of a jitted scan of ``vmap(step_one)`` over ``obs`` f32[T, B, 11]."""
    agents = obs.shape[1]

    def run(o):
        carry = jax.vmap(lambda _: init_one())(jnp.arange(agents))
        carry, out = jax.lax.scan(lambda c, x: jax.vmap(step_one)(c, x), carry, o)
        return out

    obs = jnp.asarray(obs)
    t0 = time.perf_counter()
    compiled = jax.jit(run).lower(obs).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(obs))
        times.append(time.perf_counter() - t0)
    return compile_s, statistics.median(times)


def speed(args, blocked: np.ndarray) -> dict:
    obs = walk_observations(blocked, args.agents, args.steps, args.seed)
    n = args.agents * args.steps
    rows = []
    for size in args.sizes:
        for sweeps in args.sweeps:
            cfg = W.WindowConfig(size=size, sweeps=sweeps).validate()

            def step_one(state, o, cfg=cfg):
                state = F.step(cfg, state, o)
                return state, F.field_move(state)

            compile_s, run_s = time_scan(step_one, lambda cfg=cfg: W.empty_window(cfg), obs, args.repeats)
            rows.append({"size": size, "sweeps": sweeps, "compile_s": compile_s, "run_s": run_s,
                         "agent_steps_per_s": n / run_s, "bytes_per_agent": cfg.bytes_per_agent()})
            print(f"window M={size:3d} K={sweeps}  compile {compile_s:6.2f} s  run {run_s:7.3f} s  "
                  f"{n / run_s / 1e3:8.1f} k agent-steps/s  ({cfg.bytes_per_agent():,} B/agent)", flush=True)
    mcfg = ModelConfig()
    policy = make_policy(mcfg)
    params = init_params(mcfg, jax.random.key(0))
    key = jax.random.key_data(jax.random.key(0))

    def lstm_one(carry, o):
        return policy.apply(params, carry, o, key)

    compile_s, run_s = time_scan(lstm_one, policy.init_carry, obs, args.repeats)
    print(f"paper LSTM step           compile {compile_s:6.2f} s  run {run_s:7.3f} s  "
          f"{n / run_s / 1e3:8.1f} k agent-steps/s  (same scan, same observations)", flush=True)
    return {"rows": rows, "lstm": {"compile_s": compile_s, "run_s": run_s, "agent_steps_per_s": n / run_s}}


def parse_config(text: str) -> W.WindowConfig:
    try:
        size, sweeps, border = text.split(":")
        return W.WindowConfig(size=int(size), sweeps=int(sweeps), border=border).validate()
    except ValueError:
        raise ConfigError(f"--success-configs: expected SIZE:SWEEPS:BORDER (e.g. 64:4:all), got {text!r}") from None


def success(args) -> dict:
    from jaxnav.evaluation.problems import discover_families, sample_problems, split_families, strict_sampling
    from jaxnav.evaluation.solvers import MapCache, astar_steps, run_planner_agent, scenario_batch
    from jaxnav.maps.mapio import find_scenario_files
    from jaxnav.sim.bank import build_bank
    from jaxnav.sim.gymnax_env import protocol_of
    from jaxnav.sim.rollout import rollout

    proto = protocol_of("strict")
    cache = MapCache()
    out = {}
    for family in ("dao", "maze", "random"):
        folder = movingai_root() / family
        files = find_scenario_files(folder)
        if args.split != "all":  # the same dev / test split as python -m jaxnav.evaluate --split
            kept = {p for paths in split_families(discover_families([folder]), args.split).values() for p in paths}
            files = [f for f in files if f in kept]
        scens = cache.scenarios(files)
        probs = sample_problems(family, scens, strict_sampling(300.0), args.problems, args.maps, args.seed)
        grids = cache.grids(probs)
        steps = astar_steps(probs, grids)
        bank = build_bank(grids)
        batch = scenario_batch(probs, bank, steps)
        row = {"problems": len(probs), "maps": len(grids)}
        t0 = time.perf_counter()
        dstar = run_planner_agent("dstar-lite", [probs], cache, [steps], proto)[0]
        row["dstar-lite"] = float(np.mean(dstar.success))
        print(f"{family:7s} {len(probs)} problems on {len(grids)} maps: dstar-lite {row['dstar-lite']:.1%} "
              f"({time.perf_counter() - t0:.1f} s)", flush=True)
        for cfg in args.success_configs:
            t0 = time.perf_counter()
            res = rollout(F.field_policy(cfg), None, bank, batch, proto)
            name = f"field m{cfg.size} k{cfg.sweeps} {cfg.border}"
            row[name] = float(np.mean(res.success))
            row[name + " timeout"] = float(np.mean(res.timeout))
            row[name + " collision"] = float(np.mean(res.collision))
            print(f"{family:7s} {name:22s} success {row[name]:.1%}  timeout {row[name + ' timeout']:.1%}  "
                  f"collision {row[name + ' collision']:.1%}  ({time.perf_counter() - t0:.1f} s with compile)",
                  flush=True)
        out[family] = row
    return out


def int_list(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


@cli_main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=2048)
    ap.add_argument("--steps", type=int, default=16)
    ap.add_argument("--sizes", type=int_list, default=[32, 64])
    ap.add_argument("--sweeps", type=int_list, default=[1, 2, 4])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-speed", action="store_true", help="skip the speed part")
    ap.add_argument("--success", action="store_true", help="also run the greedy field policy beside D* Lite")
    ap.add_argument("--maps", type=int, default=10)
    ap.add_argument("--problems", type=int, default=20)
    ap.add_argument("--success-configs", type=lambda s: [parse_config(x) for x in s.split(",")],
                    default=[W.WindowConfig(64, 4, "all"), W.WindowConfig(32, 4, "all")])
    ap.add_argument("--split", choices=SPLITS, default="all",
                    help="--success: only this part of each family's maps (the evaluation's dev / test split)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    for size in args.sizes:
        for sweeps in args.sweeps:
            W.WindowConfig(size=size, sweeps=sweeps).validate()
    result = {"agents": args.agents, "steps": args.steps, "jax": jax.__version__, "cpu_count": os.cpu_count(),
              "machine": platform.processor() or platform.machine(), "devices": str(jax.devices())}
    if not args.no_speed:
        from jaxnav.maps.mapio import find_scenario_files, load_pair

        files = find_scenario_files(movingai_root() / "dao") if (movingai_root() / "dao").is_dir() else []
        if files:
            grid = load_pair(files[0])[0]
            blocked, source = grid.blocked, str(files[0])
        else:
            from jaxnav.maps.generators import MapSpec, generate_pair

            blocked, source = generate_pair(MapSpec("random", 25, 0), args.seed)[0].blocked, "generated random-25"
        print(f"map {source} ({blocked.shape[0]}x{blocked.shape[1]}); {args.agents} agents x {args.steps} steps; "
              f"{jax.devices()[0].device_kind}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}", flush=True)
        result["speed"] = speed(args, blocked)
        result["speed"]["map"] = source
        result["load_average_1min"] = os.getloadavg()[0]
    if args.success:
        result["success"] = success(args)
        result["split"] = args.split
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
