"""The occupancy network's calibration on held-apart maps (``python -m jaxnav.evaluate --run RUN`` of an
``algo: occupancy`` run): on each family's problems, the free-space planner of the run's window walks (strict, 2x the
A* steps), ``samples_per_walk`` windows of each walk are kept at uniformly drawn steps
(:func:`jaxnav.training.occupancy.collect`), and on their unknown cells the network, the 5-weight baseline (the cost
map's 3 x 3 features), the training fill rate and the family's own fill rate (its maps' share of blocked cells: what
a prior knowing the family would say) are scored: log loss, Brier score, expected calibration error
(:func:`jaxnav.training.occupancy.calibration`). The time of one prediction a window is measured beside the
planner's own step (batched, compile apart, median of 3). Writes ``calibration.md`` and ``calibration.json``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.errors import JaxnavError

SCORED = ("occupancy-net", "cost-features", "fill-rate", "family-fill-rate")


def load_occupancy(run_dir: str | Path):
    """``(config, net, params, theta, summary)`` of an occupancy run folder; a one-line error names what is
    missing or damaged."""
    from flax import serialization

    from jaxnav.agents import occupancy as occ
    from jaxnav.training import config as config_lib
    from jaxnav.training.occupancy import model_files

    run_dir = Path(run_dir)
    cfg = config_lib.resolve_occupancy(run_dir / "config.yaml")
    net = occ.make_net(cfg.occupancy)
    template = net.init(jax.random.key(0), jnp.zeros((1, cfg.window.size, cfg.window.size), jnp.uint8))
    net_file, features_file = model_files(run_dir)
    loaded = []
    for path, want in ((net_file, template), (features_file, jnp.zeros(5, jnp.float32))):
        try:
            tree = serialization.from_bytes(want, path.read_bytes())
        except FileNotFoundError:
            raise JaxnavError(f"{path}: not found (an unfinished occupancy run?)") from None
        except Exception as err:
            raise JaxnavError(f"{path}: not this run's weights ({str(err).splitlines()[0] if str(err) else err})") \
                from None
        loaded.append(tree)
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (FileNotFoundError, ValueError):
        raise JaxnavError(f"{run_dir / 'summary.json'}: missing or not JSON (an unfinished occupancy run?)") from None
    return cfg, net, loaded[0], loaded[1], summary


def _time_per_window(cfg, net, params, cells: np.ndarray, repeats: int = 3) -> tuple[float, float]:
    """``(seconds a window of the network, seconds an agent-step of the planner's window step)``, batched over
    ``cells`` (u8[N, M, M]), compile apart, medians of ``repeats``."""
    from jaxnav.agents import field as field_lib
    from jaxnav.agents import window as W

    batch = jnp.asarray(cells)
    predict = jax.jit(lambda p, c: jax.nn.sigmoid(net.apply(p, c))).lower(params, batch).compile()
    n = batch.shape[0]
    obs = jnp.zeros((n, 11), jnp.float32).at[:, 8].set(0.5).at[:, 9].set(20.0)
    states = jax.vmap(lambda _: W.empty_window(cfg.window))(jnp.arange(n))
    step = jax.jit(jax.vmap(lambda s, o: field_lib.step(cfg.window, s, o))).lower(states, obs).compile()

    def median(fn):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            times.append(time.perf_counter() - t0)
        return float(np.median(times)) / n

    jax.block_until_ready(predict(params, batch))
    jax.block_until_ready(step(states, obs))
    return median(lambda: predict(params, batch)), median(lambda: step(states, obs))


def prior_agents(run_dir: str | Path) -> dict:
    """``{"occupancy-xP": Agent}``: the free-space planner on an occupancy run's window with unknown cells priced by
    its network at each of the run's ``prices`` (:func:`jaxnav.agents.occupancy.prior_field_policy`), as agents of
    the evaluation's tables (``python -m jaxnav.evaluate --prior OCC_RUN --agents ...,occupancy-x0.5``); a one-line
    error when ``run_dir`` is not a finished occupancy run."""
    from jaxnav.agents.occupancy import prior_field_policy
    from jaxnav.agents.registry import Agent
    from jaxnav.training.presets import read_kind

    config = Path(run_dir) / "config.yaml"
    if not config.is_file():
        raise JaxnavError(f"{run_dir}: not a run folder (no config.yaml)")
    if read_kind(config)[0] != "occupancy":
        raise JaxnavError(f"{run_dir}: not an occupancy run (algo: occupancy); --prior takes one")
    cfg, _, params, _, _ = load_occupancy(run_dir)
    return {f"occupancy-x{price:g}": Agent(f"occupancy-x{price:g}", prior_field_policy(cfg.window, cfg.occupancy,
                                                                                        price), params, Path(run_dir))
            for price in cfg.prices}


def planner_success(cfg, params, bank, batch) -> dict:
    """Success (strict, 2x the A* steps) on ``batch`` of the free-space planner on the run's window and of the same
    planner with unknown cells priced by the occupancy prior at each of ``cfg.prices``
    (:func:`jaxnav.agents.occupancy.prior_field_policy`), the same problems."""
    from jaxnav.agents.field import field_policy
    from jaxnav.agents.occupancy import prior_field_policy
    from jaxnav.agents.registry import Agent
    from jaxnav.sim.rollout import rollout
    from jaxnav.sim.rules import Protocol

    runs = [Agent("free-space", field_policy(cfg.window), {})]
    for price in cfg.prices:
        runs.append(Agent(f"occupancy x{price:g}", prior_field_policy(cfg.window, cfg.occupancy, price), params))
    out = {}
    for agent in runs:
        res = rollout(agent.policy, agent.params, bank, batch, Protocol.strict(), loop="stream")
        out[agent.name] = {"success": float(np.mean(np.asarray(res.success))),
                     "collisions": int(np.sum(np.asarray(res.collision)))}
    return out


def calibrate(run_dir: str | Path, families: Mapping[str, Sequence[Path]], paths_per_map: int = 20,
              maps_per_family: int = 10, max_length: float = 300.0, seed: int = 0) -> dict:
    """The calibration report of an occupancy run on ``families`` (name -> scenario files): per family the scores of
    :data:`SCORED`, the windows and cells counted, and the network's time a window beside the planner's step."""
    from jaxnav.agents import occupancy as occ
    from jaxnav.evaluation.problems import sample_problems, strict_sampling
    from jaxnav.evaluation.solvers import MapCache
    from jaxnav.planning.optimal import step_counts
    from jaxnav.sim.bank import build_bank
    from jaxnav.training.occupancy import calibration, collect, report

    cfg, net, params, theta, summary = load_occupancy(run_dir)
    cache = MapCache()
    out = {}
    timing_cells = None
    for family, paths in families.items():
        problems = sample_problems(family, cache.scenarios(paths), strict_sampling(max_length), paths_per_map,
                                   maps_per_family, seed)
        grids = cache.grids(problems)
        problems = problems.with_astar_steps(step_counts([g.blocked for g in grids], problems.map_index,
                                                         problems.start, problems.goal))
        bank = build_bank(grids)
        rng = np.random.default_rng([seed, len(family)] + [ord(c) for c in family])
        batch = problems.batch_on(bank)
        cells, truth = collect(cfg.window, bank, batch, cfg.samples_per_walk, rng)
        m = cfg.window.size
        cells, truth = cells.reshape(-1, m, m), truth.reshape(-1, m, m)
        family_fill = float(np.mean(np.concatenate([g.blocked.ravel() for g in grids])))
        out[family] = {**report(net, params, theta, summary["fill_rate"], cells, truth),
                       "family-fill-rate": calibration(np.full(cells.shape, family_fill), truth,
                                                       occ.unknown_mask(cells)),
                       "windows": int(len(cells)), "problems": int(len(problems)), "maps": list(problems.map_names),
                       "family_fill": family_fill, "success": planner_success(cfg, params, bank, batch)}
        timing_cells = cells if timing_cells is None else timing_cells
    if timing_cells is None:
        raise JaxnavError("no family to calibrate on")
    per_window, per_step = _time_per_window(cfg, net, params, timing_cells[:512])
    return {"run": str(run_dir), "window": cfg.window.size, "receptive_field": cfg.occupancy.receptive_field,
            "weights": occ.num_weights(params), "train_fill_rate": summary["fill_rate"], "families": out,
            "seconds_per_window": per_window, "seconds_per_planner_step": per_step,
            "settings": {"paths_per_map": paths_per_map, "maps_per_family": maps_per_family,
                         "max_length": max_length, "seed": seed, "samples_per_walk": cfg.samples_per_walk}}


def calibration_markdown(report: dict, command: str) -> str:
    """``calibration.md``: one table per score, families as rows."""
    lines = ["# Occupancy network: calibration on held-apart maps", "",
             f"Run `{report['run']}`; made by `{command}`.", "",
             f"Unknown cells of {report['window']}-cell windows left by the free-space planner's walks (strict, 2x "
             f"the A* steps; {report['settings']['samples_per_walk']} windows a walk at uniformly drawn steps). "
             f"`occupancy-net`: the network ({report['weights']:,} weights, receptive field "
             f"{report['receptive_field']} cells); `cost-features`: a logistic regression on the cost map's 3 x 3 "
             f"features (5 weights, the same training windows); `fill-rate`: the training windows' share of blocked "
             f"unknown cells ({report['train_fill_rate']:.3f}); `family-fill-rate`: the family's own share of "
             f"blocked cells (a prior that knows the family). Lower is better in every column.", ""]
    for score, title in (("log_loss", "Log loss (nats)"), ("brier", "Brier score"),
                         ("ece", "Expected calibration error (10 bins)")):
        head = "| family | windows | unknown cells | blocked share | " + " | ".join(SCORED) + " |"
        lines += [f"### {title}", "", head, "|---|---:|---:|---:|" + "---:|" * len(SCORED)]
        for family, fam in report["families"].items():
            net = fam["occupancy-net"]
            cells = [f"{fam[k][score]:.4f}" if fam[k][score] is not None else "-" for k in SCORED]
            share = f"{net['blocked_share']:.3f}" if net["blocked_share"] is not None else "-"
            lines.append(f"| {family} | {fam['windows']} | {net['cells']:,} | {share} | " + " | ".join(cells) + " |")
        lines.append("")
    names = list(next(iter(report["families"].values()))["success"])
    lines += ["### The planner with the prior: success (%), strict, 2x the A* steps, the same problems", "",
              "| family | problems | " + " | ".join(names) + " |", "|---|---:|" + "---:|" * len(names)]
    for family, fam in report["families"].items():
        lines.append(f"| {family} | {fam['problems']} | "
                     + " | ".join(f"{100 * fam['success'][k]['success']:.1f}" for k in names) + " |")
    lines.append("")
    lines += [f"Time: the network {1e6 * report['seconds_per_window']:.1f} us a window against the planner's own "
              f"window step {1e6 * report['seconds_per_planner_step']:.1f} us an agent-step (batched, compile apart, "
              f"median of 3).", ""]
    return "\n".join(lines)


def summary_lines(report: dict) -> list[str]:
    """One line per family: the log loss of each scored prior."""
    return [f"{family}: log loss " + ", ".join(f"{k} {fam[k]['log_loss']:.4f}" for k in SCORED
                                               if fam[k]["log_loss"] is not None)
            + f" ({fam['occupancy-net']['cells']:,} unknown cells); success "
            + ", ".join(f"{k} {100 * v['success']:.1f}" for k, v in fam["success"].items())
            for family, fam in report["families"].items()]


__all__ = ["SCORED", "calibrate", "calibration_markdown", "load_occupancy", "prior_agents", "summary_lines"]
