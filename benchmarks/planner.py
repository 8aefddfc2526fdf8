"""Speed of the planner agent (issue 18) beside the paper LSTM, and of DAgger's device teacher beside the host one.

    python benchmarks/planner.py [--part rollout|dagger|all] [--json] [--host-devices N]
        rollout: [--folder ../shared/movingai/dao] [--scenarios 4096] [--steps 128] [--size 32] [--sweeps 4]
                 [--hidden 11] [--prior 4.0] [--unknown-cost W1,..,W5] [--repeats 3] [--breakdown-agents 2048]
                 [--breakdown-steps 16] [--budget-factor F] [--stream-slots S]
        dagger:  [--dagger-folder ../shared/movingai/maze] [--problems 512] [--max-length 300] [--maps 0]
                 [--learner planner|lstm] [--beta 0.5] [--host-beta 0.5] [--dagger-repeats 3] [--dagger-slots S]
                 [--dagger-ablations]

``rollout``: four policies through :func:`jaxnav.sim.rollout.rollout`'s program in one process, on the same
``--scenarios`` problems of ``--folder`` (:func:`benchmarks.rollout.load_problems`; generated maps when it is
absent) for the same absolute ``--steps`` budget, random weights: the paper LSTM (``lstm``, LSTMCell(12) + Dense(8),
1,256 weights; the baseline), the planner agent (``planner-lstm`` of ``--hidden`` cells fed the free-space field's
neighbour distances from a ``--size`` window with ``--sweeps`` sweeps a step, prior gain ``--prior``), the field
planner alone on the same window (:func:`jaxnav.agents.field.field_policy`, no network) and the same with the learned
cost map on unknown cells (``field-costed``, weights ``--unknown-cost``: the price of the correction). Each is compiled apart
(``.lower().compile()``), run once to warm, then ``--repeats`` times (median kept). Agent-steps are the steps the
agents actually took (as ``rollout.py`` counts them); an agent that reaches its goal stops, so the agents that plan
take fewer; slot-steps (agents x loop steps, the work the batched program does either way) are printed beside them.
The timed runs of the four are interleaved (one of each in turn), so a change of load on the shared machine
falls on all of them. Then where the time goes: one jitted ``lax.scan`` of ``vmap(step)`` over
``--breakdown-agents`` random walks of ``--breakdown-steps`` steps on the folder's first map (``benchmarks/window.py``'s
method, one device, interleaved the same way): the paper LSTM's step, the whole planner agent's step, the window's
sensing alone (:func:`jaxnav.agents.window.sense`), the window + ``--sweeps`` sweeps and the window + 1 sweep.

``--budget-factor F`` gives each problem its own budget, F times its A* steps (as the evaluation's strict protocol
does: problems of every length, so walks end at very different steps), instead of ``--steps`` for all.
``--stream-slots S`` adds the paper LSTM and the planner agent rolled out with ``loop="stream"`` through S slots a
device (a slot whose agent is done takes the next scenario, the longest budgets first), each beside its own while-loop
row of the same run, and the planner agent's stream in row order (``longest_first=False``: the same outcomes).

``dagger``: labelled learner steps per second of one DAgger round on the same ``--problems`` problems (optimal
length <= ``--max-length``, drawn by :func:`jaxnav.training.dagger.draw_problems` from ``--dagger-folder``'s maps,
the first ``--maps`` of them when > 0), the same learner (``--learner``: the planner agent above with random
weights, or the paper LSTM) for both:

- device: one :func:`jaxnav.training.device_teacher.collect` (the window teacher, ``--beta``, a coin per step) and
  :func:`~jaxnav.training.device_teacher.to_steps`; run once to compile and warm, then timed;
- host, learner only: :func:`~jaxnav.training.dagger.agent_walks` (the learner's rollout, recorded cells) then
  :func:`~jaxnav.training.dagger.label_walks` with ``dstar-lite`` (its thread pool over the cores); run once to
  compile the rollout and fill the range maps (as ``dagger.collect``'s cache keeps them across rounds), then timed;
  :func:`jaxnav.planning.online.map_steps` is computed once, outside the timing (as the cache does);
- host, a round as ``dagger.collect`` runs it (when ``--host-beta`` > 0): a coin per problem, the teacher's own
  D* Lite walks (:func:`~jaxnav.training.dagger.teacher_walks`) for those, the learner for the rest, then the labels.

With ``--dagger-ablations`` also the device teacher in the problems' own order on every device, and on one device
(the program before the round was split over the devices, longest problems first): the same labels, asserted.
Each is called once first (compile, warm: its time is printed), then the timed calls of all are interleaved;
medians of ``--dagger-repeats``. The device program streams through ``--dagger-slots`` slots (default
``device_teacher.SLOTS``) on every local device; the host labels use a thread per core.

Both parts print the 1-minute load average; the JSON also has the process's CPU seconds beside its wall seconds
(``cpu_s`` / ``wall_s``: well under the cores the run could use means other jobs took the CPU). Each part takes
2-5 minutes on a loaded 2-core machine (``--part all``, the default, both). With ``--json`` the last line is one
JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import statistics
import sys
import time
from pathlib import Path

import host_devices  # noqa: E402,F401  (--host-devices sets XLA_FLAGS: before jax is imported)

# isort: split

import jax
import jax.numpy as jnp
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rollout import default_folder, load_problems  # noqa: E402
from window import walk_observations  # noqa: E402

from jaxnav.agents import coarse as C  # noqa: E402
from jaxnav.agents import field as F  # noqa: E402
from jaxnav.agents import window as W  # noqa: E402
from jaxnav.agents.config import ModelConfig  # noqa: E402
from jaxnav.agents.networks import init_params, make_policy, param_count  # noqa: E402
from jaxnav.cli import nonneg_float, nonneg_int, positive_int  # noqa: E402
from jaxnav.errors import cli_main  # noqa: E402
from jaxnav.sim.bank import pack  # noqa: E402
from jaxnav.sim.rollout import SLOTS, lower_rollout  # noqa: E402
from jaxnav.sim.rules import Protocol  # noqa: E402

PARTS = ("rollout", "dagger", "all")


def carry_bytes(policy) -> int:
    """Bytes of one agent's carry."""
    return int(sum(np.asarray(x).nbytes for x in jax.tree_util.tree_leaves(policy.init_carry())))


def load() -> float:
    return os.getloadavg()[0]


def window_config(args) -> W.WindowConfig:
    """The window of ``--size``, ``--sweeps`` and ``--coarse``."""
    return W.WindowConfig(size=args.size, sweeps=args.sweeps, coarse=args.coarse).validate()


def planner_config(args, window: W.WindowConfig | None = None) -> ModelConfig:
    return ModelConfig(kind="planner-lstm", hidden=args.hidden, field_prior=args.prior,
                       window=window_config(args) if window is None else window)


# ----------------------------------------------------------------------------------------------------- rollout


def interleaved(runs: list, repeats: int) -> list[list[float]]:
    """Wall seconds of ``repeats`` calls of each callable, taken in turn (run 1 of each, then run 2 of each, ...), so
    that a change of load on the shared machine falls on every one of them alike."""
    times: list[list[float]] = [[] for _ in runs]
    for _ in range(repeats):
        for i, run in enumerate(runs):
            t0 = time.perf_counter()
            jax.block_until_ready(run())
            times[i].append(time.perf_counter() - t0)
    return times


def rollout_rows(policies, bank, batch, protocol, repeats: int) -> list[dict]:
    """Per ``(name, policy, params)``: compile time, median run time, agent-steps/s and slot-steps/s of its rollout
    on the batch (each compiled apart and run once to warm, then the timed runs interleaved)."""
    rows, runs = [], []
    for name, policy, params, *options in policies:
        options = options[0] if options else {}
        t0 = time.perf_counter()
        compiled, args = lower_rollout(policy, params, bank, batch, protocol, **options)
        compile_s = time.perf_counter() - t0
        out = jax.block_until_ready(compiled(*args))  # warm
        steps = np.asarray(out["steps"])[: len(batch)]
        stream = options.get("loop") == "stream"
        rows.append({"policy": name, "weights": param_count(params) if params else 0,
                     "carry_bytes_per_agent": carry_bytes(policy), "compile_s": compile_s,
                     "agent_steps": int(steps.sum()), "loop": options.get("loop", "while"),
                     "slots": options.get("slots"),
                     # the while loop runs every agent to the last agent's budget; a stream's slots take the next
                     # scenario when theirs is done (idle only at the end): its slot-steps are not counted
                     "slot_steps": None if stream else len(batch) * int(steps.max()),
                     "success": float(np.mean(np.asarray(out["success"])[: len(batch)]))})
        runs.append(lambda compiled=compiled, args=args: compiled(*args))
    for row, times in zip(rows, interleaved(runs, repeats)):
        run_s = statistics.median(times)
        row.update(run_s=run_s, run_s_all=times, agent_steps_per_s=row["agent_steps"] / run_s,
                   slot_steps_per_s=None if row["slot_steps"] is None else row["slot_steps"] / run_s)
    return rows


def breakdown(args, blocked: np.ndarray) -> list[dict]:
    """Agent-steps/s of one step alone (no simulator): ``benchmarks/window.py``'s jitted scan of ``vmap(step)`` over
    random walks, compiled apart, the timed runs interleaved."""
    obs = jnp.asarray(walk_observations(blocked, args.breakdown_agents, args.breakdown_steps, args.seed))
    agents, n = args.breakdown_agents, args.breakdown_agents * args.breakdown_steps
    key = jax.random.key_data(jax.random.key(0))
    steps = []  # (name, step_one, init_one)
    for label, cfg in (("paper lstm", ModelConfig(kind="lstm")), ("planner agent (whole step)", planner_config(args))):
        policy, params = make_policy(cfg), init_params(cfg, jax.random.key(args.seed))
        steps.append((label, lambda c, o, policy=policy, params=params: policy.apply(params, c, o, key),
                      policy.init_carry))
    wcfgs = [dataclasses.replace(window_config(args), sweeps=k) for k in sorted({args.sweeps, 1}, reverse=True)]
    if args.coarse.on:  # the fine level alone beside the two levels
        wcfgs.append(W.WindowConfig(size=args.size, sweeps=args.sweeps))

    def sense_only(state, o, w=wcfgs[0]):
        state = W.sense(w, state, o)
        return state, F.field_move(state)

    steps.append((f"window M={args.size} sense only", sense_only, lambda w=wcfgs[0]: W.empty_window(w)))
    for w in wcfgs:
        def window_step(state, o, w=w):
            state = F.step(w, state, o)
            return state, F.field_move(state)

        label = f"window M={args.size} + {w.sweeps} sweep(s)" + (f" + coarse {F.field_name(w)}" if w.coarse.on else "")
        steps.append((label, window_step, lambda w=w: W.empty_window(w)))
    rows, runs = [], []
    for name, step_one, init_one in steps:
        def run(o, step_one=step_one, init_one=init_one):
            carry = jax.vmap(lambda _: init_one())(jnp.arange(agents))
            return jax.lax.scan(lambda c, x: jax.vmap(step_one)(c, x), carry, o)[1]

        t0 = time.perf_counter()
        compiled = jax.jit(run).lower(obs).compile()
        rows.append({"step": name, "compile_s": time.perf_counter() - t0})
        jax.block_until_ready(compiled(obs))  # warm
        runs.append(lambda compiled=compiled: compiled(obs))
    for row, times in zip(rows, interleaved(runs, args.repeats)):
        row.update(run_s=statistics.median(times), run_s_all=times,
                   agent_steps_per_s=n / statistics.median(times), us_per_agent_step=statistics.median(times) / n * 1e6)
        print(f"  {row['step']:<34} compile {row['compile_s']:6.2f} s  run {row['run_s']:7.3f} s  "
              f"{row['agent_steps_per_s'] / 1e3:9.1f} k agent-steps/s  {row['us_per_agent_step']:7.2f} us/agent-step",
              flush=True)
    return rows


def baseline_policies(args) -> list:
    """``--baseline M:K``: the planner agent and the field planner on that (one-level) window, for the same run."""
    if args.baseline is None:
        return []
    window = W.WindowConfig(size=args.baseline[0], sweeps=args.baseline[1]).validate()
    cfg = planner_config(args, window)
    hidden = args.baseline_hidden or args.hidden
    cfg = dataclasses.replace(cfg, hidden=hidden)
    return [(f"planner-lstm base {window.size}:{window.sweeps}", make_policy(cfg), init_params(cfg, jax.random.key(args.seed))),
            (f"field base {window.size}:{window.sweeps}", F.field_policy(window), {})]


def rollout_part(args) -> dict:
    t0 = time.perf_counter()
    pairs, source = load_problems(args.folder, args.scenarios, args.seed)
    if args.budget_factor:  # each problem's own budget: the strict protocol's factor times its A* steps
        bank, batch = pack(pairs)
        protocol = Protocol.strict(name="bench", budget_factor=args.budget_factor)
        budget = f"{args.budget_factor:g}x the A* steps (longest {int(np.max(batch.astar_steps)) * args.budget_factor:.0f})"
    else:
        bank, batch = pack(pairs, astar_steps=[np.zeros(len(s), np.int32) for _, s in pairs])
        protocol = Protocol.strict(name="bench", budget_steps=args.steps)
        budget = f"{args.steps} steps"
    load_s = time.perf_counter() - t0
    lstm_cfg, planner_cfg = ModelConfig(kind="lstm"), planner_config(args)
    devices = jax.local_devices()
    print(f"rollout: {source}: {len(batch)} scenarios on {bank.num_maps} maps (loaded in {load_s:.1f} s), budget "
          f"{budget}; {len(devices)} x {devices[0].device_kind}, load average {load():.1f}", flush=True)
    lstm_params = init_params(lstm_cfg, jax.random.key(args.seed))
    planner_params = init_params(planner_cfg, jax.random.key(args.seed))
    stream = ([] if not args.stream_slots else
              [(f"lstm stream-{args.stream_slots}", make_policy(lstm_cfg), lstm_params,
                {"loop": "stream", "slots": args.stream_slots}),
               (f"planner-lstm stream-{args.stream_slots}", make_policy(planner_cfg), planner_params,
                {"loop": "stream", "slots": args.stream_slots}),
               # the queue in row order (the stream before it took the longest budgets first): the same outcomes
               (f"planner-lstm stream-{args.stream_slots} rows", make_policy(planner_cfg), planner_params,
                {"loop": "stream", "slots": args.stream_slots, "longest_first": False})])
    rows = rollout_rows([("lstm", make_policy(lstm_cfg), lstm_params),
                         ("planner-lstm", make_policy(planner_cfg), planner_params),
                         ("field", F.field_policy(planner_cfg.window), {}),
                         ("field-costed", F.field_policy(dataclasses.replace(planner_cfg.window,
                                                                             unknown_cost=args.unknown_cost)), {}),
                         *baseline_policies(args), *stream],
                        bank, batch, protocol, args.repeats)
    for r in rows:
        slot = "-" if r["slot_steps_per_s"] is None else f"{r['slot_steps_per_s'] / 1e6:7.4f} M"
        print(f"  {r['policy']:<24} {r['weights']:>5,} weights, carry {r['carry_bytes_per_agent']:>6,} B/agent, "
              f"compile {r['compile_s']:5.2f} s, run {r['run_s']:7.3f} s (median of {args.repeats}), "
              f"{r['agent_steps_per_s'] / 1e6:7.4f} M agent-steps/s ({r['agent_steps']:,} steps; "
              f"{slot} slot-steps/s), success {r['success']:.3f}", flush=True)
    base = rows[0]
    for r in rows:
        r["agent_steps_ratio_to_lstm"] = r["agent_steps_per_s"] / base["agent_steps_per_s"]
        r["slot_steps_ratio_to_lstm"] = (None if r["slot_steps_per_s"] is None
                                         else r["slot_steps_per_s"] / base["slot_steps_per_s"])
    for r in rows[1:]:
        slot = ("" if r["slot_steps_ratio_to_lstm"] is None else f", {r['slot_steps_ratio_to_lstm']:.4f} (slot-steps/s); "
                f"lstm is {1 / r['slot_steps_ratio_to_lstm']:.1f}x faster per slot")
        print(f"  {r['policy']} / lstm: {r['agent_steps_ratio_to_lstm']:.4f} (agent-steps/s){slot}")
    by_name = {r["policy"]: r for r in rows}
    if args.stream_slots:
        for name in ("lstm", "planner-lstm"):
            r = by_name[f"{name} stream-{args.stream_slots}"]
            r["ratio_to_while"] = r["agent_steps_per_s"] / by_name[name]["agent_steps_per_s"]
            print(f"  {r['policy']} / {name} (while loop): {r['ratio_to_while']:.2f}x agent-steps/s")
        r, rows_order = (by_name[f"planner-lstm stream-{args.stream_slots}{x}"] for x in ("", " rows"))
        assert r["agent_steps"] == rows_order["agent_steps"] and r["success"] == rows_order["success"]
        r["ratio_to_rows_order"] = r["agent_steps_per_s"] / rows_order["agent_steps_per_s"]
        print(f"  {r['policy']} (longest budgets first) / {rows_order['policy']} (row order): "
              f"{r['ratio_to_rows_order']:.2f}x agent-steps/s (the same steps and successes)")
    print(f"  load average {load():.1f}")
    print(f"where the time goes: one step alone, {args.breakdown_agents} agents x {args.breakdown_steps} steps of "
          f"random walks on {pairs[0][0].name}, one device", flush=True)
    steps = breakdown(args, pairs[0][0].blocked)
    return {"source": source, "scenarios": len(batch), "maps": bank.num_maps, "steps": args.steps, "budget_factor": args.budget_factor, "stream_slots": args.stream_slots,
            "load_s": load_s, "size": args.size, "sweeps": args.sweeps, "hidden": args.hidden, "prior": args.prior,
            "coarse": dataclasses.asdict(args.coarse), "baseline": args.baseline,
            "devices": len(devices), "device_kind": devices[0].device_kind, "rows": rows, "breakdown": steps,
            "breakdown_agents": args.breakdown_agents, "breakdown_steps": args.breakdown_steps,
            "load_average_1min_end": load()}


# ------------------------------------------------------------------------------------------------------ dagger


def dagger_part(args) -> dict:
    from jaxnav.maps.mapio import find_scenario_files, land_only, load_pair
    from jaxnav.planning.online import map_steps
    from jaxnav.sim.bank import build_bank
    from jaxnav.training import dagger, device_teacher

    t0 = time.perf_counter()
    files = find_scenario_files(args.dagger_folder)
    if args.maps:
        files = files[: args.maps]
    pairs = [(g, land_only(g, s)) for g, s in map(load_pair, files)]
    grids = [g for g, _ in pairs]
    load_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    problems = dagger.draw_problems(pairs, args.problems, args.max_length, np.random.default_rng(args.seed))
    draw_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    bank = build_bank(grids)
    bank_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    steps_list = map_steps(grids)
    map_steps_s = time.perf_counter() - t0
    model_cfg = planner_config(args) if args.learner == "planner" else ModelConfig(kind="lstm")
    params = init_params(model_cfg, jax.random.key(args.seed))
    policy = make_policy(model_cfg)
    window = window_config(args)
    shared = args.learner == "planner"  # as dagger.collect: the planner learner's window is the teacher's
    devices = jax.local_devices()
    print(f"dagger: {args.dagger_folder}: {len(problems.start)} problems (optimal <= {args.max_length:g}, mean A* "
          f"steps {problems.astar_steps.mean():.1f}) on {len(grids)} maps; load {load_s:.1f} s, draw {draw_s:.1f} s, "
          f"bank {bank_s:.1f} s, map_steps {map_steps_s:.1f} s; learner {model_cfg.kind} ({param_count(params):,} "
          f"random weights); teacher window M={args.size} K={args.sweeps}; {len(devices)} x "
          f"{devices[0].device_kind}, load average {load():.1f}", flush=True)

    def device_round(**options):
        def run():
            labelled = device_teacher.collect(policy, params, window, bank, problems.batch_on(bank),
                                              Protocol.strict(), args.beta, jax.random.key(args.seed + 1),
                                              mixing="step", shared=shared, slots=args.dagger_slots, **options)
            return labelled, device_teacher.to_steps(labelled)
        return run

    range_maps: dict = {}  # map index -> ranges, filled by the first call and kept (dagger.collect's cache)
    parts: dict[str, list] = {}  # host: (learner rollout, teacher walks, labels) seconds of each call

    def host_round(name: str, host_beta: float):
        def run():
            t1 = time.perf_counter()
            cells = [np.zeros((0, 2), np.int32)] * len(problems.start)
            by_teacher = np.random.default_rng(args.seed + 2).random(len(problems.start)) < host_beta
            learner = np.flatnonzero(~by_teacher)
            if len(learner):
                agent_cells, _ = dagger.agent_walks(model_cfg, params, pairs, problems.take(learner), bank)
                for j, i in enumerate(learner):
                    cells[i] = agent_cells[j]
            t2 = time.perf_counter()
            teach = np.flatnonzero(by_teacher)
            if len(teach):
                for j, w in zip(teach, dagger.teacher_walks("dstar-lite", pairs, problems.take(teach), steps_list)):
                    cells[j] = w
            t3 = time.perf_counter()
            steps = dagger.label_walks("dstar-lite", pairs, problems, cells, range_maps=range_maps,
                                       steps_list=steps_list)
            parts.setdefault(name, []).append((t2 - t1, t3 - t2, time.perf_counter() - t3))
            return steps
        return run

    # the device teacher as it runs (every local device, longest problems first) and, for the record of what each of
    # those two choices pays, in the problems' own order and on one device in that order (the same labels)
    rounds = [("device", device_round()), ("host", host_round("host", 0.0))]
    if args.dagger_ablations:
        rounds += [("device-given-order", device_round(longest_first=False)),
                   ("device-one-given-order", device_round(longest_first=False, devices=devices[:1]))]
    if args.host_beta > 0:
        rounds.append(("host-round", host_round("host-round", args.host_beta)))
    rows, outs = {}, {}
    for name, fn in rounds:  # the first call of each: compile (device program, learner rollout) and warm
        t1 = time.perf_counter()
        outs[name] = fn()
        rows[name] = {"first_call_s": time.perf_counter() - t1}
    for (name, _), times in zip(rounds, interleaved([fn for _, fn in rounds], args.dagger_repeats)):
        run_s = statistics.median(times)
        rows[name].update(run_s=run_s, run_s_all=times)
    lab, st = outs["device"]
    d = rows["device"]
    n = int(lab.active.sum())
    d.update(labelled_steps=n, to_steps=int(len(st.action)), compile_s_approx=d["first_call_s"] - d["run_s"],
             steps_per_s=n / d["run_s"], teacher_steps=int(lab.by_teacher.sum()), loop_steps=int(lab.active.shape[1]),
             active_fraction=n / lab.active.size, mixed_success=float(np.mean(lab.success)),
             slots=args.dagger_slots, devices=len(devices))
    print(f"  device teacher   {n:>8,} labelled steps ({d['teacher_steps']:,} by the teacher; budgets up to "
          f"{lab.active.shape[1]} steps, {d['active_fraction']:.0%} of problems x budget walked; streamed through "
          f"{args.dagger_slots} slots a device, {len(devices)} device(s)), "
          f"first call {d['first_call_s']:6.2f} s, run {d['run_s']:6.3f} s (median of {args.dagger_repeats}), "
          f"{n / d['run_s'] / 1e3:8.1f} k steps/s; mixed success {d['mixed_success']:.3f}", flush=True)
    for name, what in (("device-given-order", "every device, the problems in their order"),
                       ("device-one-given-order", "one device, the problems in their order")):
        if name not in rows:
            continue
        other, r = outs[name][0], rows[name]
        for a, b in zip(lab, other, strict=True):  # the same labels, walks and outcomes: only the time may differ
            np.testing.assert_array_equal(a, b)
        r.update(labelled_steps=n, steps_per_s=n / r["run_s"], longest_first_over_this=r["run_s"] / d["run_s"])
        print(f"  device teacher   {n:>8,} labelled steps ({what}; the same labels), run {r['run_s']:6.3f} s (median "
              f"of {args.dagger_repeats}), {n / r['run_s'] / 1e3:8.1f} k steps/s; as it runs / this: "
              f"{r['longest_first_over_this']:.2f}x", flush=True)
    for name, host_beta in (("host", 0.0), ("host-round", args.host_beta)):
        if name not in rows:
            continue
        r = rows[name]
        n = int(len(outs[name].action))
        roll, walk, label = (statistics.median(p[k] for p in parts[name][1:]) for k in range(3))
        r.update(host_beta=host_beta, labelled_steps=n, steps_per_s=n / r["run_s"], learner_rollout_s=roll,
                 teacher_walks_s=walk, label_walks_s=label, first_call_parts_s=list(parts[name][0]))
        what = "learner rollout + dstar-lite labels" if host_beta == 0 else \
            f"coin per problem beta {host_beta:g}: learner rollout + dstar-lite walks + labels"
        print(f"  {name:<16} {n:>8,} labelled steps ({what}), first call {r['first_call_s']:6.2f} s, run "
              f"{r['run_s']:6.3f} s (median of {args.dagger_repeats}: rollout {roll:.3f} s, teacher walks {walk:.3f} s, "
              f"labels {label:.3f} s), {n / r['run_s'] / 1e3:8.1f} k steps/s", flush=True)
    for name in [k for k in rows if not k.startswith("device")]:
        ratio = rows["device"]["steps_per_s"] / rows[name]["steps_per_s"]
        rows[name]["device_over_this"] = ratio
        print(f"  device / {name}: {ratio:.2f} (labelled steps per second)")
    print(f"  load average {load():.1f}")
    return {"folder": str(args.dagger_folder), "problems": int(len(problems.start)), "maps": len(grids),
            "max_length": args.max_length, "mean_astar_steps": float(problems.astar_steps.mean()),
            "learner": model_cfg.kind, "learner_weights": param_count(params), "beta": args.beta,
            "window": {"size": args.size, "sweeps": args.sweeps, "coarse": dataclasses.asdict(args.coarse)},
            "load_s": load_s, "draw_s": draw_s,
            "bank_s": bank_s, "map_steps_s": map_steps_s, "devices": len(devices), "rows": rows,
            "load_average_1min_end": load()}


# -------------------------------------------------------------------------------------------------------- main


def cost_weights(text: str) -> tuple[float, ...]:
    """``--unknown-cost``: five comma-separated numbers (:data:`jaxnav.agents.window.COST_FEATURES`'s weights)."""
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected {len(W.COST_FEATURES)} comma-separated numbers, got {text!r}") from None
    if len(values) != len(W.COST_FEATURES):
        raise argparse.ArgumentTypeError(f"expected {len(W.COST_FEATURES)} comma-separated numbers, got {text!r}")
    return values


def coarse_spec(text: str) -> C.CoarseConfig:
    """``--coarse C:B:K[:WALL]``: a coarse level of C x C blocks of B cells, K sweeps a step, wall_cost WALL."""
    parts = text.split(":")
    try:
        if len(parts) not in (3, 4):
            raise ValueError
        cfg = C.CoarseConfig(size=int(parts[0]), block=int(parts[1]), sweeps=int(parts[2]),
                             wall_cost=float(parts[3]) if len(parts) == 4 else C.CoarseConfig.wall_cost)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected C:B:K or C:B:K:WALL (integers, WALL a number), got {text!r}") from None
    return cfg


def window_spec(text: str) -> tuple[int, int]:
    """``--baseline M:K``: a one-level window of M cells, K sweeps a step."""
    try:
        m, k = (int(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected M:K (two integers), got {text!r}") from None
    return m, k


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--part", choices=PARTS, default="all")
    p.add_argument("--folder", type=Path, default=default_folder(), help="rollout: Moving AI folder (default dao)")
    p.add_argument("--scenarios", type=positive_int, default=4096)
    p.add_argument("--steps", type=positive_int, default=128, help="rollout: step budget of every scenario")
    p.add_argument("--budget-factor", type=nonneg_float, default=0.0,
                   help="rollout: instead of --steps, each problem's budget is this times its A* steps (0: off)")
    p.add_argument("--stream-slots", type=nonneg_int, default=0,
                   help="rollout: also the lstm and the planner agent with loop=stream through this many slots (0: off)")
    p.add_argument("--size", type=positive_int, default=32, help="window size M (agent and teacher)")
    p.add_argument("--sweeps", type=positive_int, default=4, help="field sweeps K a step (agent and teacher)")
    p.add_argument("--coarse", type=coarse_spec, default=C.CoarseConfig(), metavar="C:B:K[:WALL]",
                   help="a coarse level under the window (agent and teacher): C x C blocks of B cells, K sweeps")
    p.add_argument("--baseline", type=window_spec, default=None, metavar="M:K",
                   help="rollout: also the planner agent and field planner on a one-level M-cell window, K sweeps")
    p.add_argument("--baseline-hidden", type=positive_int, default=None, help="the baseline agent's LSTM cells")
    p.add_argument("--hidden", type=positive_int, default=11, help="the planner agent's LSTM cells")
    p.add_argument("--prior", type=float, default=4.0, help="the planner agent's field_prior")
    p.add_argument("--unknown-cost", type=cost_weights, default=(0.2, 0.1, 0.05, 0.0, 0.0), metavar="W1,..,W5",
                   help="rollout: the field-costed row's cost map weights (its speed does not depend on them)")
    p.add_argument("--repeats", type=positive_int, default=3, help="rollout: timed runs (median kept)")
    p.add_argument("--breakdown-agents", type=positive_int, default=2048)
    p.add_argument("--breakdown-steps", type=positive_int, default=16)
    p.add_argument("--dagger-folder", type=Path, default=default_folder().parent / "maze")
    p.add_argument("--problems", type=positive_int, default=512)
    p.add_argument("--max-length", type=float, default=300.0)
    p.add_argument("--maps", type=int, default=0, help="dagger: only the first MAPS maps of the folder (0: all)")
    p.add_argument("--learner", choices=("planner", "lstm"), default="planner")
    p.add_argument("--beta", type=float, default=0.5, help="dagger: the device teacher's per-step beta")
    p.add_argument("--host-beta", type=float, default=0.5,
                   help="dagger: also time a host round with this per-problem beta (0: skip)")
    p.add_argument("--dagger-repeats", type=positive_int, default=3)
    p.add_argument("--dagger-ablations", action="store_true",
                   help="dagger: also the device teacher in the problems' own order, on every device and on one")
    p.add_argument("--dagger-slots", type=positive_int, default=SLOTS,
                   help=f"dagger: the device teacher's slots a device (default {SLOTS})")
    p.add_argument("--host-devices", type=positive_int, default=None,
                   help="split the CPU into this many XLA devices (set before jax is imported)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    window_config(args)  # a bad --size / --sweeps / --coarse: one line
    if args.baseline is not None:
        W.WindowConfig(size=args.baseline[0], sweeps=args.baseline[1]).validate()
    wall0 = time.perf_counter()
    result = {"jax": jax.__version__, "cpu_count": os.cpu_count(), "host_devices": args.host_devices,
              "load_average_1min_start": load()}
    if args.part in ("rollout", "all"):
        result["rollout"] = rollout_part(args)
    if args.part in ("dagger", "all"):
        result["dagger"] = dagger_part(args)
    result["load_average_1min_end"] = load()
    usage = resource.getrusage(resource.RUSAGE_SELF)
    result["cpu_s"], result["wall_s"] = usage.ru_utime + usage.ru_stime, time.perf_counter() - wall0
    print(f"cpu {result['cpu_s']:.1f} s in {result['wall_s']:.1f} s wall (since start-up of main); load average "
          f"{result['load_average_1min_start']:.1f} at the start, {result['load_average_1min_end']:.1f} at the end")
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
