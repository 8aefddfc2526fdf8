"""Fitting the field's learned cost map (``algo: field-fit``): evolution strategies on the planner's own success.

The cost map (:func:`jaxnav.agents.field.cost_map`, ``window.unknown_cost``) has five weights. The field it
prices is repaired across steps in the carry, so a gradient of the walk's outcome through it would be
backpropagation through every sweep of every step of the walk (at 64 cells, 4 sweeps and 600 steps, about
40 GB of saved fields for a batch of 256): out of reach here. Its weights are few, and the planner needs no
network, so they are fitted the way a few parameters of a simulator are: antithetic evolution strategies
(Salimans et al. 2017) on the batched rollout of :func:`jaxnav.agents.field.costed_field_policy`, whose
parameters are the weights (one compiled rollout serves every candidate).

Each generation ``g``:

1. ``problems`` problems are drawn from the TRAINING maps of ``data`` (:func:`jaxnav.training.dagger.draw_problems`,
   the generator ``default_rng([seed, g])``), the same for every candidate (common random numbers);
2. ``pairs`` directions ``eps ~ N(0, I)`` (same generator); the candidates ``theta +- sigma eps`` and ``theta``;
3. each candidate is rolled out once under the strict protocol with the largest of ``budgets`` (times the A*
   steps); its fitness is the mean over ``budgets`` of the share of problems solved within that budget (the
   walk is deterministic, so one rollout gives every smaller budget), which rewards shorter walks as well as
   reaching the goal, and is smoother in ``theta`` than one budget's success;
4. the gradient estimate ``sum_i (F(theta + sigma eps_i) - F(theta - sigma eps_i)) eps_i / (2 pairs sigma)`` is
   ascended by Adam (:func:`optimizer_spec`), one step a generation.

The host loop, checkpoints (``theta`` and Adam's state after every generation: ``--resume`` continues bitwise),
``metrics.jsonl`` (one line per generation: the centre's fitness and success, the candidates' mean, ``theta``)
and the bar are :func:`jaxnav.training.harness.train`'s. The run folder also holds ``fit.yaml`` (the resolved
preset), ``summary.json`` and ``unknown_cost.yaml``: the fitted weights as a window's ``unknown_cost:`` line, to
put into a planner preset (``configs/planner-costed.yaml`` holds the values one such run printed).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxnav.agents import field as field_lib
from jaxnav.agents.window import COST_FEATURES
from jaxnav.fileio import atomic_write_text
from jaxnav.sim.rules import Protocol, step_budget
from jaxnav.training import config as config_lib
from jaxnav.training import harness, optim
from jaxnav.training.config import FitConfig

RESUME_IGNORES = ("keep_checkpoints", "max_seconds")


def fitness(success: np.ndarray, steps: np.ndarray, astar_steps: np.ndarray, budgets) -> float:
    """The mean over ``budgets`` (factors of the A* steps) of the share of problems solved within that budget
    (``success`` bool[N], ``steps`` i32[N] of a rollout under the largest budget, ``astar_steps`` i32[N])."""
    shares = [np.mean(success & (steps <= step_budget(Protocol.strict(budget_factor=float(b)), astar_steps, np)))
              for b in budgets]
    return float(np.mean(shares))


def candidates(theta: np.ndarray, eps: np.ndarray, sigma: float) -> np.ndarray:
    """f32[2 P + 1, F]: ``theta + sigma eps_i`` (P rows), ``theta - sigma eps_i`` (P rows), then ``theta``."""
    return np.concatenate([theta + sigma * eps, theta - sigma * eps, theta[None]]).astype(np.float32)


def gradient(scores: np.ndarray, eps: np.ndarray, sigma: float) -> np.ndarray:
    """f32[F]: the antithetic estimate of the fitness's gradient from the candidates' ``scores`` (order of
    :func:`candidates`)."""
    p = eps.shape[0]
    diff = scores[:p] - scores[p: 2 * p]
    return (diff[:, None] * eps).sum(axis=0).astype(np.float32) / np.float32(2 * p * sigma)


def optimizer_spec(cfg: FitConfig) -> optim.OptimizerSpec:
    """The weights' optimizer: Adam at ``learning_rate``, constant, optax's epsilon."""
    return optim.OptimizerSpec("adam", cfg.learning_rate)


def fit_plan(cfg: FitConfig, pairs, bank, files: dict[str, str]) -> harness.Plan:
    """The harness plan of ``cfg``: one unit per generation over the training ``pairs`` (their ``bank``)."""
    from jaxnav.sim.rollout import rollout
    from jaxnav.training.dagger import draw_problems

    policy = field_lib.costed_field_policy(dataclasses.replace(cfg.window, unknown_cost=()))
    protocol = Protocol.strict(budget_factor=float(max(cfg.budgets)))
    optimizer = optim.make_optimizer(optimizer_spec(cfg))
    start = np.asarray(cfg.window.unknown_cost or (0.0,) * len(COST_FEATURES), np.float32)

    def init():
        theta = jnp.asarray(start)
        return {"theta": theta, "opt": optimizer.init(theta)}

    def advance(state, done, wall):
        t0 = time.perf_counter()
        rng = np.random.default_rng([cfg.seed, done])
        problems = draw_problems(pairs, cfg.problems, cfg.data.max_path_length, rng)
        batch = problems.batch_on(bank)
        theta = np.asarray(state["theta"], np.float32)
        eps = rng.standard_normal((cfg.pairs, theta.size)).astype(np.float32)
        scores, solved = [], []
        for cand in candidates(theta, eps, cfg.sigma):
            res = rollout(policy, jnp.asarray(cand), bank, batch, protocol, record_cells=False)
            success, steps = np.asarray(res.success, bool), np.asarray(res.steps)
            scores.append(fitness(success, steps, problems.astar_steps, cfg.budgets))
            solved.append(fitness(success, steps, problems.astar_steps, (2.0,)))
        scores = np.asarray(scores)
        grad = gradient(scores, eps, cfg.sigma)
        updates, opt = optimizer.update(-jnp.asarray(grad), state["opt"], state["theta"])
        new_theta = state["theta"] + updates
        line = {"generation": done + 1, "fitness": float(scores[-1]), "success_2x": float(solved[-1]),
                "candidates_mean": float(scores[:-1].mean()), "candidates_best": float(scores[:-1].max()),
                "theta": [float(x) for x in theta], "gradient": [float(x) for x in grad],
                "seconds": time.perf_counter() - t0}
        text = f"fitness {scores[-1]:.3f} success(2x) {solved[-1]:.3f}"
        return {"theta": new_theta, "opt": opt}, 1, [line], text

    return harness.Plan(
        total=cfg.generations, init=init, advance=advance, tree=lambda s: s,
        untree=lambda template, tree, meta: tree, meta=lambda s, done: {"generation": done},
        checkpoint_due=lambda done: True, step_key="generation", desc="field-fit", unit="generation",
        keep_checkpoints=cfg.keep_checkpoints, max_seconds=cfg.max_seconds, files=files)


def weights_yaml(theta) -> str:
    """The fitted weights as a window's ``unknown_cost:`` line (with the features named in a comment)."""
    values = ", ".join(f"{float(x):.4f}" for x in theta)
    return f"# {', '.join(COST_FEATURES)}\nunknown_cost: [{values}]\n"


def run(cfg: FitConfig, out: str | Path, resume: bool = False, quiet: bool = False, log=None) -> dict:
    """Fit the cost map as ``cfg`` says into run folder ``out``; returns the summary."""
    from jaxnav.sim.bank import build_bank
    from jaxnav.training.dagger import training_pairs

    log = log or (lambda msg: print(msg, file=sys.stderr))
    out = Path(out)
    harness.guard(out, resume)
    if resume and (out / "fit.yaml").is_file():
        harness.check_compatible(config_lib.resolve_fit(out / "fit.yaml"), cfg, RESUME_IGNORES, str(out))
    pairs = training_pairs(cfg.data, progress=not quiet)
    bank = build_bank([g for g, _ in pairs])
    log(f"field-fit: {len(pairs)} training maps, {cfg.generations} generations of {2 * cfg.pairs + 1} rollouts "
        f"on {cfg.problems} problems (window {cfg.window.size}, {cfg.window.sweeps} sweeps)")
    plan = fit_plan(cfg, pairs, bank, {"fit.yaml": config_lib.to_yaml(cfg)})
    result = harness.train(plan, out, resume=resume, progress=not quiet, log=log)
    theta = [float(x) for x in np.asarray(result.state["theta"])]
    atomic_write_text(out / "unknown_cost.yaml", weights_yaml(theta))
    last = result.lines[-1] if result.lines else {}
    summary = {"name": cfg.name, "algo": "field-fit", "generations": result.done, "unknown_cost": theta,
               "features": list(COST_FEATURES), "last_fitness": last.get("fitness"),
               "last_success_2x": last.get("success_2x"), "seconds": result.wall()}
    harness.write_summary(out, summary)
    return summary


__all__ = ["candidates", "fit_plan", "fitness", "gradient", "run", "weights_yaml"]
