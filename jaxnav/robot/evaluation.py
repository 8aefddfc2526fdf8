"""Online tests of a trained robot agent in the continuous simulator: success rate against goal distance.

Trials are random start and goal cells (free in the inflated grid, A*-reachable) drawn per
straight-line distance bin (``eval.bins``), with a random start heading. The agent drives
closed-loop: scan, features, one LSTM step, the arg-max action (turn sign ``eval.turn_sign``), the
kinematics of :mod:`jaxnav.robot.world`. The scanner has the config's 720 beams over [-90, +90)
deg, or any other count (``beams``: the same trials driven with each, the sections averaged from
the coarser or finer scan, :func:`jaxnav.robot.features.section_means_by`). An episode succeeds
when the robot's centre comes within ``eval.success_radius`` of the goal, fails on a collision or
when its step budget (``budget_factor`` x the A* length in steps + ``min_budget``) runs out. The whole batch is one
``lax.scan`` jitted at the edge (:func:`make_rollout`).
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.reporting.stats import wilson_interval
from jaxnav.reporting.tables import write_results
from jaxnav.robot import features as F
from jaxnav.robot import lidar
from jaxnav.robot import model as M
from jaxnav.robot.config import RobotConfig
from jaxnav.robot.traces import Planner
from jaxnav.robot.world import Pose, segment_hits, wrap_angle


class RobotTrials(NamedTuple):
    """``N`` online trials: starts f32[N, 3] (x, y, heading), goals f32[N, 2], budgets i32[N], distances (m)."""

    starts: np.ndarray
    goals: np.ndarray
    budgets: np.ndarray
    distances: np.ndarray
    astar_m: np.ndarray  # f32[N] A* path length (m)


class RobotWalks(NamedTuple):
    """What the robot drove on N trials: ``success``/``collided`` bool[N], ``steps`` i32[N], and the time-major
    traces ``poses`` f32[T+1, N, 3] (x, y, heading) and ``sections`` f32[T, N, 8] (the scan's section means).
    Not :class:`jaxnav.sim.outcome.Outcome`: the continuous world has poses, not cells (see ``README.md``)."""

    success: np.ndarray
    collided: np.ndarray
    steps: np.ndarray
    poses: np.ndarray
    sections: np.ndarray


def sample_problems(planner: Planner, bins: tuple[float, ...], per_bin: int, seed: int, budget_factor: float,
                    min_budget: int, fixed_budget: int = 0) -> RobotTrials:
    """``per_bin`` problems in each straight-distance bin ``[bins[i], bins[i+1])`` (fewer where none fit), seeded."""
    rng = np.random.default_rng(seed)
    step = planner.teacher.speed * planner.teacher.dt
    rows = []
    for lo, hi in itertools.pairwise(bins):
        for _ in range(per_bin):
            found = planner.sample_problem(rng, lo, hi)
            if found is None:
                break
            start, goal, _, length = found
            budget = fixed_budget if fixed_budget > 0 else math.ceil(budget_factor * length / step) + min_budget
            rows.append((start[0], start[1], rng.uniform(-math.pi, math.pi), goal[0], goal[1], budget,
                         math.hypot(goal[0] - start[0], goal[1] - start[1]), length))
    a = np.asarray(rows, np.float64).reshape(-1, 8)
    return RobotTrials(a[:, :3].astype(np.float32), a[:, 3:5].astype(np.float32), a[:, 5].astype(np.int32),
                       a[:, 6].astype(np.float32), a[:, 7].astype(np.float32))


class _State(NamedTuple):
    pose: Pose
    carry: tuple
    prev: jnp.ndarray
    done: jnp.ndarray
    success: jnp.ndarray
    collided: jnp.ndarray
    steps: jnp.ndarray


def make_rollout(scan_map: lidar.ScanMap, scan: lidar.ScanSettings, radius: float, scaling: M.Scaling,
                 goal_angle: str, turn_sign: float, success_radius: float, step_m: float, max_steps: int):
    """``fn(params, starts f32[N, 3], goals f32[N, 2], budgets i32[N])`` -> the fields of :class:`RobotWalks`
    (jitted)."""
    res = scan.resolution
    section, _ = F.beam_sections(scan.angle_min, scan.angle_increment, scan.num_beams)

    def step(params, goals, budgets, s: _State, _):
        ranges = lidar.scan_many(scan_map, scan, s.pose)
        sections = F.section_means_by(ranges, section)
        dist, ang = F.goal_terms(s.pose.x, s.pose.y, s.pose.heading, goals[:, 0], goals[:, 1], goal_angle)
        x = F.assemble(sections, dist, ang, s.pose.heading, s.prev)
        carry, logits = M.step_logits(params, scaling, s.carry, x)
        action = jnp.argmax(logits, -1).astype(jnp.int32)
        heading = wrap_angle(s.pose.heading + F.action_turn(action, turn_sign))
        turned = Pose(s.pose.x, s.pose.y, heading)
        hit = jax.vmap(lambda p: segment_hits(scan_map.blocked, res, radius, p, step_m))(turned)
        moved = Pose(s.pose.x + step_m * jnp.cos(heading), s.pose.y + step_m * jnp.sin(heading), heading)
        go = ~s.done & ~hit
        pose = jax.tree_util.tree_map(lambda a, b: jnp.where(go, a, b), moved, s.pose)
        arrived = go & (jnp.hypot(goals[:, 0] - pose.x, goals[:, 1] - pose.y) < success_radius)
        steps = s.steps + (~s.done).astype(jnp.int32)
        collided = s.collided | (~s.done & hit)
        done = s.done | hit | arrived | (steps >= budgets)
        new = _State(pose, carry, jnp.where(s.done, s.prev, action), done, s.success | arrived, collided, steps)
        return new, (jnp.stack([pose.x, pose.y, pose.heading], -1), sections)

    def rollout(params, starts, goals, budgets):
        n = starts.shape[0]
        s0 = _State(Pose(starts[:, 0], starts[:, 1], starts[:, 2]), M.carry_for(params, (n,)),
                    jnp.zeros(n, jnp.int32), jnp.zeros(n, bool), jnp.zeros(n, bool), jnp.zeros(n, bool),
                    jnp.zeros(n, jnp.int32))
        s, (poses, sections) = jax.lax.scan(lambda c, t: step(params, goals, budgets, c, t), s0, None, length=max_steps)
        return s.success, s.collided, s.steps, jnp.concatenate([starts[None], poses]), sections

    return jax.jit(rollout)


def run_problems(cfg: RobotConfig, params, planner: Planner, problems: RobotTrials,
                 beams: int | None = None) -> RobotWalks:
    """Drive the agent on ``problems`` in ``planner``'s world (``beams``: that many scanner beams); host arrays."""
    from jaxnav.robot.training import scaling_of, scan_settings

    world = planner.world
    scan = scan_settings(cfg) if beams is None else lidar.with_beams(scan_settings(cfg), beams)
    fn = make_rollout(lidar.prepare(world.blocked, world.resolution), scan, cfg.teacher.radius,
                      scaling_of(cfg), cfg.labels.goal_angle, cfg.eval.turn_sign, cfg.eval.success_radius,
                      cfg.teacher.speed * cfg.teacher.dt, int(problems.budgets.max()))
    out = fn(params, jnp.asarray(problems.starts), jnp.asarray(problems.goals), jnp.asarray(problems.budgets))
    return RobotWalks(*(np.asarray(a) for a in out))


def bin_table(problems: RobotTrials, outcome: RobotWalks, bins: tuple[float, ...]) -> list[dict]:
    """One row a distance bin: problems, successes, rate and its 95% Wilson interval, collisions."""
    rows = []
    for lo, hi in itertools.pairwise(bins):
        sel = (problems.distances >= lo) & (problems.distances < hi)
        n, k = int(sel.sum()), int(outcome.success[sel].sum())
        low, high = wilson_interval(k, n)
        rows.append({"from_m": lo, "to_m": hi, "problems": n, "successes": k, "rate": k / n if n else None,
                     "wilson_low": low, "wilson_high": high, "collisions": int(outcome.collided[sel].sum())})
    return rows


def summary_of(problems: RobotTrials, outcome: RobotWalks, within: float = 3.0) -> dict:
    """Success within ``within`` metres and overall, with Wilson intervals."""
    out = {}
    for label, sel in ((f"within_{within:g}m", problems.distances < within),
                       ("all", np.ones_like(problems.distances, bool))):
        n, k = int(sel.sum()), int(outcome.success[sel].sum())
        low, high = wilson_interval(k, n)
        out[label] = {"problems": n, "successes": k, "rate": k / n if n else None,
                      "wilson_low": low, "wilson_high": high}
    return out


def results_markdown(cfg: RobotConfig, train_summary: dict, rows: list[dict], summary: dict, command: str) -> str:
    """results.md text: accuracy, the success table, the switches in force."""
    lines = [f"# Robot run `{cfg.name}`: results", "", f"Command: `{command}`", ""]
    if train_summary:
        ts = train_summary
        lines += [(f"Validation accuracy {ts['val_accuracy']:.4f} (parameters kept: {ts['kept']}, "
                   f"epoch {ts['kept_epoch']}; final epoch {ts['final_val_accuracy']:.4f}), "
                   f"training accuracy {ts['train_accuracy']:.4f}, "
                   f"{ts['train_samples']} / {ts['val_samples']} samples."), ""]
    for label, s in summary.items():
        rate = "n/a" if s["rate"] is None else f"{100 * s['rate']:.1f}%"
        lines.append(f"- success {label.replace('_', ' ')}: {s['successes']}/{s['problems']} = {rate} "
                     f"(95% Wilson {100 * s['wilson_low']:.1f}-{100 * s['wilson_high']:.1f}%)")
    lines += ["", "| start-goal distance (m) | problems | successes | rate | 95% Wilson | collisions |",
              "|---|---|---|---|---|---|"]
    for r in rows:
        rate = "n/a" if r["rate"] is None else f"{100 * r['rate']:.1f}%"
        lines.append(f"| {r['from_m']:g}-{r['to_m']:g} | {r['problems']} | {r['successes']} | {rate} | "
                     f"{100 * r['wilson_low']:.1f}-{100 * r['wilson_high']:.1f}% | {r['collisions']} |")
    lb, ev = cfg.labels, cfg.eval
    lines += ["", f"Switches: goal_angle={lb.goal_angle}, from_yaw={lb.from_yaw}, wrap_yaw={lb.wrap_yaw}, "
              f"lag={lb.lag}, round_ranges={lb.round_ranges}, turn_sign={ev.turn_sign:g}; success radius "
              f"{ev.success_radius:g} m; budget " + (f"{ev.fixed_budget} steps" if ev.fixed_budget else
                                                      f"{ev.budget_factor:g} x A* steps + {ev.min_budget}"), ""]
    return "\n".join(lines)


def plot_examples(path: str | Path, world, problems: RobotTrials, outcome: RobotWalks, picks: list[int],
                  scan_angles: np.ndarray) -> Path:
    """Figures 13-14 style: map, the robot's trace (red), the goal (green arrow), section averages (purple)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxnav.reporting.plots import save_figure

    cols = max(min(len(picks), 2), 1)
    rows = -(-max(len(picks), 1) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.5 * cols, 4.2 * rows), squeeze=False)
    wm, hm = world.size_m
    mids = scan_angles.reshape(F.NUM_SECTIONS, -1).mean(-1)
    for ax, i in zip(axes.ravel(), picks):
        ax.imshow(world.blocked, origin="lower", cmap="gray_r", extent=(0, wm, 0, hm), vmin=0, vmax=1.4)
        n = int(outcome.steps[i])
        p = outcome.poses[: n + 1, i]
        ax.plot(p[:, 0], p[:, 1], "-", color="tab:red", lw=1)
        ax.quiver(p[:-1, 0], p[:-1, 1], np.cos(p[:-1, 2]), np.sin(p[:-1, 2]), color="tab:red", scale=40, width=0.004)
        gx, gy = problems.goals[i]
        ax.annotate("", xy=(gx, gy), xytext=(gx - 0.6, gy - 0.6),
                    arrowprops={"arrowstyle": "-|>", "color": "tab:green", "lw": 2.5})
        k = max(n // 2, 0)
        if k < outcome.sections.shape[0]:
            x, y, h = outcome.poses[k, i]
            d = outcome.sections[k, i]
            ax.plot(x + d * np.cos(h + mids), y + d * np.sin(h + mids), "o", color="tab:purple", ms=4)
            for dd, m in zip(d, mids):
                ax.plot([x, x + dd * np.cos(h + m)], [y, y + dd * np.sin(h + m)], color="tab:purple", lw=0.5, alpha=0.6)
        verdict = "success" if outcome.success[i] else ("collision" if outcome.collided[i] else "out of steps")
        ax.set_title(f"{problems.distances[i]:.1f} m apart: {verdict} in {n} steps", fontsize=9)
        ax.set_xlim(0, wm)
        ax.set_ylim(0, hm)
        ax.set_aspect("equal")
    for ax in axes.ravel()[len(picks):]:
        ax.axis("off")
    return save_figure(fig, path)


def plot_success_curve(path: str | Path, rows: list[dict], title: str) -> Path:
    """Success rate per distance bin with 95% Wilson intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxnav.reporting.plots import save_figure

    rows = [r for r in rows if r["problems"]]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    mid = [0.5 * (r["from_m"] + r["to_m"]) for r in rows]
    rate = [r["rate"] for r in rows]
    err = [[r["rate"] - r["wilson_low"] for r in rows], [r["wilson_high"] - r["rate"] for r in rows]]
    ax.errorbar(mid, rate, yerr=err, fmt="o-", capsize=3)
    ax.axvline(3.0, color="gray", ls=":", lw=1)
    ax.set_xlabel("straight start-goal distance (m)")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def pick_examples(problems: RobotTrials, outcome: RobotWalks, count: int) -> list[int]:
    """Indices of up to ``count`` examples: the longest successes first, then failures."""
    order = np.argsort(-problems.distances, kind="stable")
    wins = [int(i) for i in order if outcome.success[i]]
    losses = [int(i) for i in order if not outcome.success[i]]
    half = count - min(count // 2, len(losses))
    return (wins[:half] + losses[: count - min(half, len(wins))])[:count]


def scanner_rows(cfg: RobotConfig, params, planner: Planner, problems: RobotTrials, beams: tuple[int, ...],
                 base: tuple[int, RobotWalks] | None = None) -> list[dict]:
    """One row a beam count: the same ``problems`` driven with ``beams[i]`` beams (``base``: (count, outcome) run)."""
    out = []
    for b in beams:
        outcome = base[1] if base is not None and b == base[0] else run_problems(cfg, params, planner, problems, b)
        out.append({"beams": b, "summary": summary_of(problems, outcome), "bins": bin_table(problems, outcome,
                                                                                           cfg.eval.bins)})
    return out


def scanner_markdown(scanners: list[dict]) -> str:
    """results.md's table of success against the scanner's beam count (same trials)."""
    head = next(iter(scanners[0]["summary"]))
    lines = ["## Scanner beams (the same trials; the 8 sections averaged from each scan)", "",
             f"| beams over [-90, +90) deg | success {head.replace('_', ' ')} (95% Wilson) | all (95% Wilson) | "
             + " | ".join(f"{r['from_m']:g}-{r['to_m']:g} m" for r in scanners[0]["bins"]) + " |",
             "|---|---|---|" + "---|" * len(scanners[0]["bins"])]
    for row in scanners:
        cells = []
        for s in row["summary"].values():
            rate = "n/a" if s["rate"] is None else f"{100 * s['rate']:.1f}%"
            cells.append(f"{s['successes']}/{s['problems']} = {rate} "
                         f"({100 * s['wilson_low']:.1f}-{100 * s['wilson_high']:.1f}%)")
        bins = ["n/a" if r["rate"] is None else f"{100 * r['rate']:.0f}%" for r in row["bins"]]
        lines.append(f"| {row['beams']} | " + " | ".join(cells + bins) + " |")
    return "\n".join(lines + [""])


def evaluate_run(run_dir: str | Path, per_bin: int | None = None, seed: int | None = None, plots: bool = True,
                 command: str = "", beams: tuple[int, ...] = ()) -> dict:
    """Online tests of the run in ``run_dir``: writes results.md/results.json (and eval/*.png); the payload.

    ``beams``: also drive the same trials with each of these scanner beam counts (``payload["scanners"]``,
    one row each, and a table in results.md); the main results stay those of the trained 720-beam scanner.
    """
    from jaxnav.robot.training import load_run, scan_settings, world_of

    for b in beams:
        lidar.with_beams(lidar.ScanSettings(resolution=1.0), b)  # a bad count fails before any work
    run_dir = Path(run_dir)
    cfg, params = load_run(run_dir)
    summary_path = run_dir / "summary.json"
    train_summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    world = world_of(cfg.map)
    planner = Planner(world, cfg.teacher)
    ev = cfg.eval
    problems = sample_problems(planner, ev.bins, ev.problems_per_bin if per_bin is None else per_bin,
                               ev.seed if seed is None else seed, ev.budget_factor, ev.min_budget, ev.fixed_budget)
    outcome = run_problems(cfg, params, planner, problems)
    rows = bin_table(problems, outcome, ev.bins)
    summary = summary_of(problems, outcome)
    scanners = scanner_rows(cfg, params, planner, problems, tuple(beams), (scan_settings(cfg).num_beams, outcome))
    files = {}
    if plots:
        angles = lidar.beam_angles(scan_settings(cfg))
        files["examples"] = str(plot_examples(run_dir / "eval" / "robot-examples.png", world, problems, outcome,
                                              pick_examples(problems, outcome, ev.pictures), angles))
        files["success_curve"] = str(plot_success_curve(run_dir / "eval" / "robot-success.png", rows,
                                                        f"{cfg.name}: online success vs distance"))
    payload = {"task": "robot", "run": str(run_dir), "command": command, "training": train_summary,
               "summary": summary, "bins": rows, "files": files,
               "problems": len(problems.distances), "mean_steps": float(outcome.steps.mean())}
    text = results_markdown(cfg, train_summary, rows, summary, command)
    if scanners:
        payload["scanners"] = scanners
        text += "\n" + scanner_markdown(scanners)
    write_results(run_dir, text, payload)
    return payload
