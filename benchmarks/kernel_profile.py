"""Where the planner agent's time goes: a per-kernel profile of its streamed rollout, beside the paper LSTM's.

    python benchmarks/kernel_profile.py [--folder ../shared/movingai/dao] [--scenarios 2048] [--steps 128]
                                        [--slots 64] [--size 32] [--sweeps 4] [--hidden 11] [--prior 4.0]
                                        [--top 12] [--trace DIR] [--json]

Each policy (the paper LSTM, the baseline; the planner agent of ``--hidden`` cells on a ``--size`` window with
``--sweeps`` sweeps, random weights) is rolled out as ``benchmarks/planner.py`` does (``--scenarios`` Dragon Age
problems, ``--steps`` steps, streamed through ``--slots`` slots, one XLA device), compiled apart, run once to warm,
timed once untraced, then once under ``jax.profiler`` with XLA's per-kernel trace events on
(``--xla_cpu_enable_xprof_traceme``, set by this script before jax is imported). Every kernel (XLA fusion) is given
the part of the agent it computes from the JAX name scopes in its metadata (``window.sense``, ``window.edges``,
``field.sources``, ``field.sweeps``, ``field.move``, ``network``, ``simulator``; the rest is the rollout loop's
own: the queue, the slots' restarts, the records), and the table gives each part's kernel time an agent-step and
its share, then the ``--top`` kernels. The traced run is slower than the untraced one (an event a kernel): both
are printed, and the shares, not the absolute times, are the profile's figure.

Needs ``xprof`` to read the trace (``pip install xprof``; not a jaxnav dependency). ``--trace DIR`` keeps the raw
trace there (open it with ``xprof DIR``); by default it goes to a temporary folder. With ``--json`` the last line is
one JSON object.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import re
import sys
import tempfile
import time
from pathlib import Path

if "jax" not in sys.modules:  # the per-kernel trace events must be on before XLA starts
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_enable_xprof_traceme=true").strip()

import jax  # noqa: E402
import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from rollout import default_folder, load_problems  # noqa: E402

from jaxnav.agents import window as W  # noqa: E402
from jaxnav.agents.config import ModelConfig  # noqa: E402
from jaxnav.agents.networks import init_params, make_policy  # noqa: E402
from jaxnav.cli import nonneg_float, positive_int  # noqa: E402
from jaxnav.errors import JaxnavError, cli_main  # noqa: E402
from jaxnav.sim.bank import pack  # noqa: E402
from jaxnav.sim.rollout import lower_rollout  # noqa: E402
from jaxnav.sim.rules import Protocol  # noqa: E402

# the name scopes of the agent's parts (jax.named_scope in jaxnav.agents.window / field / networks, jaxnav.sim.rollout)
PARTS = ("window.sense", "window.edges", "field.sources", "field.sweeps", "field.move", "network", "simulator")
LOOP = "rollout loop"  # every other kernel: the stream's queue, the slots' restarts, the records


_CONTAINERS = ("while", "conditional", "call", "tuple", "get-tuple-element", "parameter", "constant", "bitcast")


def kernel_parts(hlo_text: str) -> dict[str, str]:
    """``{kernel name: part}`` from the compiled HLO: the first of :data:`PARTS` among the name scopes of the
    instruction's op_name (``.../vmap(field.sweeps)/...``); loops and other containers are left out (their events
    span their body's kernels)."""
    parts = {}
    for line in hlo_text.splitlines():
        m = re.match(r"\s*(?:ROOT )?%(\S+) = .*? ([a-z][a-z-]*)\(.*?op_name=\"([^\"]*)\"", line)
        if m and m.group(2) not in _CONTAINERS:
            scopes = set(re.split(r"[/()]", m.group(3)))
            parts[m.group(1)] = next((p for p in PARTS if p in scopes), LOOP)
    return parts


def _xprof():
    """xprof's trace converter, or a one-line error (checked before any work)."""
    try:
        from xprof.convert import raw_to_tool_data
    except ImportError as e:
        raise JaxnavError("benchmarks/kernel_profile.py reads the trace with xprof: pip install xprof") from e
    return raw_to_tool_data


def kernel_times(trace_dir: str) -> tuple[dict[str, float], dict[str, int]]:
    """``({kernel: total us}, {kernel: calls})`` of the XLA kernels in the trace under ``trace_dir``."""
    raw_to_tool_data = _xprof()
    files = [str(p) for p in Path(trace_dir).rglob("*.xplane.pb")]
    if not files:
        raise JaxnavError(f"{trace_dir}: no trace was written")
    data, _ = raw_to_tool_data.xspace_to_tool_data(files, "trace_viewer", {})
    total, calls = collections.defaultdict(float), collections.Counter()
    for event in json.loads(data)["traceEvents"]:
        name = event.get("name", "")
        if event.get("ph") == "X" and not name.startswith(("end:", "$")):
            total[name] += float(event.get("dur", 0.0))
            calls[name] += 1
    return total, calls


def profile_one(label: str, folder: str, policy, params, bank, batch, protocol, slots: int) -> dict:
    """One policy's streamed rollout: timed untraced, then traced into ``folder``; its kernels by part."""
    compiled, args = lower_rollout(policy, params, bank, batch, protocol, loop="stream", slots=slots)
    parts = kernel_parts(compiled.as_text())
    out = jax.block_until_ready(compiled(*args))  # warm
    steps = int(np.asarray(out["steps"]).sum())
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    untraced = time.perf_counter() - t0
    jax.profiler.start_trace(folder)
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    traced = time.perf_counter() - t0
    jax.profiler.stop_trace()
    total, calls = kernel_times(folder)
    kernels = {k: v for k, v in total.items() if k in parts}  # XLA's kernels (not the runtime's own events)
    by_part = collections.defaultdict(float)
    for k, v in kernels.items():
        by_part[parts[k]] += v
    kernel_us = sum(kernels.values())
    return {"label": label, "agent_steps": steps, "untraced_s": untraced, "traced_s": traced,
            "kernel_s": kernel_us / 1e6, "untraced_us_per_step": untraced / steps * 1e6,
            "parts": {p: {"us_per_step": by_part[p] / steps, "share": by_part[p] / kernel_us}
                      for p in (*PARTS, LOOP) if by_part.get(p)},
            "kernels": sorted(({"name": k, "part": parts[k], "calls": calls[k], "us_per_call": v / calls[k],
                                "share": v / kernel_us} for k, v in kernels.items()), key=lambda r: -r["share"])}


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--folder", type=Path, default=default_folder())
    parser.add_argument("--scenarios", type=positive_int, default=2048)
    parser.add_argument("--steps", type=positive_int, default=128)
    parser.add_argument("--slots", type=positive_int, default=64)
    parser.add_argument("--size", type=positive_int, default=32)
    parser.add_argument("--sweeps", type=positive_int, default=4)
    parser.add_argument("--hidden", type=positive_int, default=11)
    parser.add_argument("--prior", type=nonneg_float, default=4.0)
    parser.add_argument("--top", type=positive_int, default=12)
    parser.add_argument("--trace", type=Path, default=None, help="keep the raw traces in this folder")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    window = W.WindowConfig(size=args.size, sweeps=args.sweeps).validate()
    _xprof()
    if args.trace is not None:  # a folder the traces can go to, before any work
        try:
            args.trace.mkdir(parents=True, exist_ok=True)
            tempfile.TemporaryFile(dir=args.trace).close()
        except OSError as e:
            raise JaxnavError(f"--trace {args.trace}: cannot write there ({e.strerror or e})") from e
    pairs, source = load_problems(args.folder, args.scenarios, args.seed)
    bank, batch = pack(pairs, astar_steps=[np.zeros(len(s), np.int32) for _, s in pairs])
    protocol = Protocol.strict(name="bench", budget_steps=args.steps)
    device = jax.devices()[0]
    print(f"profile: {source}: {len(batch)} scenarios, {args.steps} steps, stream-{args.slots}, one device "
          f"({device.device_kind}, {platform.processor() or platform.machine()}), load average "
          f"{os.getloadavg()[0]:.1f}", flush=True)
    configs = [("paper lstm", "paper-lstm", ModelConfig(kind="lstm")),
               (f"planner agent M={args.size} K={args.sweeps}", "planner-agent",
                ModelConfig(kind="planner-lstm", hidden=args.hidden, field_prior=args.prior, window=window))]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        trace_dir = str(args.trace) if args.trace else tmp
        for label, folder, cfg in configs:
            policy, params = make_policy(cfg), init_params(cfg, jax.random.key(args.seed))
            row = profile_one(label, os.path.join(trace_dir, folder), policy, params, bank, batch, protocol,
                              args.slots)
            rows.append(row)
            print(f"  {label}: {row['agent_steps']:,} agent-steps, {row['untraced_us_per_step']:.2f} us an agent-step "
                  f"untraced ({row['untraced_s']:.3f} s), traced {row['traced_s']:.3f} s ({row['kernel_s']:.3f} s "
                  f"in kernels)", flush=True)
            for part, v in row["parts"].items():
                print(f"    {part:14s} {v['us_per_step']:7.3f} us an agent-step  {100 * v['share']:5.1f} %")
            for k in row["kernels"][:args.top]:
                print(f"      {100 * k['share']:5.1f} %  {k['us_per_call']:8.2f} us x {k['calls']:6d}  "
                      f"{k['part']:14s} {k['name']}")
    base, planner = rows
    ratio = planner["untraced_us_per_step"] / base["untraced_us_per_step"]
    print(f"  the planner agent's step is {ratio:.1f}x the paper LSTM's (untraced, same run)")
    if args.json:
        print(json.dumps({"source": source, "scenarios": len(batch), "steps": args.steps, "slots": args.slots,
                          "jax": jax.__version__, "rows": rows, "planner_over_lstm": ratio}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
