"""Training the occupancy network (``algo: occupancy``): supervised learning of "is this unknown cell blocked?" on
the windows the free-space planner's walks leave on the training maps, whose truth is known.

1. ``problems`` problems are drawn from the training maps of ``data`` (:func:`jaxnav.training.dagger.draw_problems`,
   the generator ``default_rng([seed, 0])``) and walked by the free-space planner on ``window``
   (:func:`jaxnav.agents.field.field_policy`, strict rules, 2x the A* steps, the recorded cells);
2. each walk is replayed through the window's sensing (:func:`windows_along`: the same cell states the planner had,
   since sensing depends on the observations only) and ``samples_per_walk`` windows are kept at uniformly drawn
   steps, in map order, beside the truth of every cell (:func:`jaxnav.agents.occupancy.truth`);
3. the walks on the last ``val_fraction`` of the maps (by map order) give the validation windows, the others the
   training windows; :class:`~jaxnav.agents.occupancy.OccupancyNet` and the 5-weight baseline
   (:func:`jaxnav.agents.occupancy.features_logit`, a logistic regression on the cost map's features) are fitted by
   Adam on the same minibatches, the binary cross-entropy over the unknown cells; the fill-rate baseline is the
   share of blocked cells among the training windows' unknown ones.

The host loop, checkpoints (both models and their Adam states after every ``log_every`` updates: ``--resume``
continues bitwise), ``metrics.jsonl`` and the bar are :func:`jaxnav.training.harness.train`'s. The run folder holds
``config.yaml`` (the resolved preset: ``python -m jaxnav.evaluate`` reads the calibration's settings from it),
``models/occupancy.msgpack`` and ``models/features.msgpack`` (the weights), ``summary.json`` (the validation
calibration of the three: log loss, Brier score, expected calibration error).
"""

from __future__ import annotations

import functools
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxnav.agents import occupancy as occ
from jaxnav.agents import window as W
from jaxnav.sim.bank import MapBank, ScenarioBatch, ranges_at
from jaxnav.sim.rules import Protocol
from jaxnav.sim.sensing import observe
from jaxnav.training import config as config_lib
from jaxnav.training import harness, optim
from jaxnav.training.config import OccupancyRunConfig

RESUME_IGNORES = ("keep_checkpoints", "max_seconds", "prices")
ECE_BINS = 10


# ---------------------------------------------------------------------------- windows along walks


def windows_along(window: W.WindowConfig, bank: MapBank, batch: ScenarioBatch, cells, picks):
    """``(cells u8[N, S, M, M], truth bool[N, S, M, M])``: the window (map order) of each walk after the observation
    at each step of ``picks`` (i32[N, S], 0 <= pick <= the walk's steps), and the truth of its cells.

    ``cells`` i32[N, T + 1, 2]: the recorded walks (:func:`jaxnav.sim.rollout.rollout`, ``record_cells``); each is
    replayed through :func:`jaxnav.agents.window.sense` (the observation at each cell: its ranges, the goal's angle
    and distance), a scan over its T + 1 cells. One compiled program per window and shapes."""
    return _windows_program(window, bank, batch.map_index, batch.goal, jnp.asarray(cells), jnp.asarray(picks))


@functools.partial(jax.jit, static_argnames=("window",))
def _windows_program(window: W.WindowConfig, bank: MapBank, map_index, goal, cells, picks):
    m = window.size

    def one(map_index, goal, walk, pick):
        def body(carry, t):
            state, buf_cells, buf_truth = carry
            pos = walk[t]
            state = W.sense(window, state, observe(ranges_at(bank, map_index, pos), pos, goal, 0))
            hit = pick == t
            buf_cells = jnp.where(hit[:, None, None], occ.map_order(state)[None], buf_cells)
            buf_truth = jnp.where(hit[:, None, None], occ.truth(bank, map_index, pos, m)[None], buf_truth)
            return (state, buf_cells, buf_truth), None

        s = pick.shape[0]
        init = (W.empty_window(window), jnp.zeros((s, m, m), jnp.uint8), jnp.zeros((s, m, m), bool))
        (_, out_cells, out_truth), _ = jax.lax.scan(body, init, jnp.arange(walk.shape[0]))
        return out_cells, out_truth

    return jax.vmap(one)(map_index, goal, cells, picks)


def collect(window: W.WindowConfig, bank: MapBank, batch: ScenarioBatch, samples: int, rng: np.random.Generator):
    """``(cells u8[N, S, M, M], truth bool[N, S, M, M])``: the free-space planner's walks on ``batch`` (strict, 2x the
    A* steps) and ``samples`` windows of each at steps drawn uniformly from its walk (``rng``)."""
    from jaxnav.agents.field import field_policy
    from jaxnav.sim.rollout import rollout

    res = rollout(field_policy(window), {}, bank, batch, Protocol.strict(), record_cells=True, loop="stream")
    steps = np.asarray(res.steps)
    picks = np.floor(rng.random((steps.size, samples)) * (steps[:, None] + 1)).astype(np.int32)
    cells, truth = windows_along(window, bank, batch, np.asarray(res.cells), picks)
    return np.asarray(cells), np.asarray(truth)


# ---------------------------------------------------------------------------- calibration


def calibration(prob, truth, mask) -> dict:
    """Log loss (nats), Brier score and expected calibration error (:data:`ECE_BINS` equal-width bins) of the
    probabilities ``prob`` (f64/f32[...]) against ``truth`` (bool[...]) over the cells of ``mask`` (bool[...]); the
    number of cells and the share blocked among them."""
    p = np.clip(np.asarray(prob, np.float64)[mask], 1e-7, 1 - 1e-7)
    y = np.asarray(truth, bool)[mask].astype(np.float64)
    n = int(y.size)
    if n == 0:
        return {"cells": 0, "blocked_share": None, "log_loss": None, "brier": None, "ece": None}
    bins = np.minimum((p * ECE_BINS).astype(np.int64), ECE_BINS - 1)
    count = np.bincount(bins, minlength=ECE_BINS)
    gap = np.abs(np.bincount(bins, weights=p, minlength=ECE_BINS) - np.bincount(bins, weights=y, minlength=ECE_BINS))
    return {"cells": n, "blocked_share": float(y.mean()),
            "log_loss": float(-np.mean(y * np.log(p) + (1 - y) * np.log1p(-p))),
            "brier": float(np.mean((p - y) ** 2)), "ece": float(gap.sum() / max(count.sum(), 1))}


def predict(net: occ.OccupancyNet, params, theta, cells, chunk: int = 256):
    """``(net probabilities, baseline probabilities)`` f32[N, M, M] of windows ``cells`` u8[N, M, M], in chunks of
    ``chunk`` windows (the last one padded: one compiled program per network and window size)."""
    cells = np.asarray(cells)
    n = len(cells)
    padded = np.concatenate([cells, np.zeros((-n % chunk, *cells.shape[1:]), cells.dtype)]) if n % chunk else cells
    outs = [_predict_program(net, params, theta, jnp.asarray(padded[i: i + chunk]))
            for i in range(0, len(padded), chunk)]
    return (np.concatenate([np.asarray(a) for a, _ in outs])[:n], np.concatenate([np.asarray(b) for _, b in outs])[:n])


@functools.partial(jax.jit, static_argnames=("net",))
def _predict_program(net: occ.OccupancyNet, params, theta, cells):
    return (jax.nn.sigmoid(net.apply(params, cells)),
            jax.nn.sigmoid(occ.features_logit(theta, occ.map_features(cells))))


def report(net, params, theta, fill: float, cells, truth) -> dict:
    """The calibration (:func:`calibration`) of the network, the 5-weight baseline and the constant ``fill`` on the
    unknown cells of ``cells`` u8[N, M, M] against ``truth`` bool[N, M, M]."""
    p_net, p_lin = predict(net, params, theta, cells)
    mask = occ.unknown_mask(cells)
    return {"occupancy-net": calibration(p_net, truth, mask), "cost-features": calibration(p_lin, truth, mask),
            "fill-rate": calibration(np.full(cells.shape, fill), truth, mask)}


# ---------------------------------------------------------------------------- training


def _loss(logits, truth, mask):
    bce = optax.sigmoid_binary_cross_entropy(logits, truth.astype(jnp.float32))
    return jnp.sum(jnp.where(mask, bce, 0.0)) / jnp.maximum(jnp.sum(mask), 1)


def _optimizer(learning_rate: float):
    """The network's and the baseline's optimizer: Adam at ``learning_rate``, constant (the one builder)."""
    return optim.make_optimizer(optim.OptimizerSpec("adam", learning_rate))


def _loss_fn(net: occ.OccupancyNet, models, cells, truth):
    mask = occ.unknown_mask(cells)
    return (_loss(net.apply(models["net"], cells), truth, mask)
            + _loss(occ.features_logit(models["features"], occ.map_features(cells)), truth, mask))


@functools.partial(jax.jit, static_argnames=("net", "learning_rate"))
def _run_unit(net: occ.OccupancyNet, learning_rate: float, state, picks, cells, truth):
    """``log_every`` Adam steps (a scan over the minibatch indices ``picks`` i32[U, B]) of both models; the windows
    are arguments, not constants of the program, and one program serves every run of the same network."""
    optimizer = _optimizer(learning_rate)

    def body(state, idx):
        models = {"net": state["net"], "features": state["features"]}
        loss, grads = jax.value_and_grad(functools.partial(_loss_fn, net))(models, cells[idx], truth[idx])
        up_net, opt_net = optimizer.update(grads["net"], state["opt_net"], state["net"])
        up_f, opt_f = optimizer.update(grads["features"], state["opt_features"], state["features"])
        return {"net": optax.apply_updates(state["net"], up_net), "opt_net": opt_net,
                "features": optax.apply_updates(state["features"], up_f), "opt_features": opt_f}, loss

    return jax.lax.scan(body, state, picks)


def occupancy_plan(cfg: OccupancyRunConfig, train, val, files: dict[str, str]) -> harness.Plan:
    """The harness plan of ``cfg``: one unit per ``log_every`` Adam steps on the training windows ``train`` (``(cells,
    truth)``), the validation windows ``val`` scored after each unit."""
    net = occ.make_net(cfg.occupancy)
    optimizer = _optimizer(cfg.learning_rate)
    cells, truth = jnp.asarray(train[0]), jnp.asarray(train[1])
    mask = occ.unknown_mask(train[0])
    fill = float(np.asarray(train[1])[mask].mean()) if mask.any() else 0.5
    units = -(-cfg.updates // cfg.log_every)

    def init():
        params = net.init(jax.random.key(cfg.seed), cells[:1])
        theta = jnp.zeros(5, jnp.float32).at[0].set(jnp.log(fill / (1 - fill)))
        return {"net": params, "features": theta, "opt_net": optimizer.init(params),
                "opt_features": optimizer.init(theta)}

    def advance(state, done, wall):
        t0 = time.perf_counter()
        n = min(cfg.log_every, cfg.updates - done * cfg.log_every)
        picks = np.random.default_rng([cfg.seed, 1, done]).integers(0, cells.shape[0], (n, cfg.batch))
        state, losses = _run_unit(net, cfg.learning_rate, state, jnp.asarray(picks, jnp.int32), cells, truth)
        scores = report(net, state["net"], state["features"], fill, *val)
        line = {"unit": done + 1, "updates": done * cfg.log_every + n, "train_loss": float(np.mean(losses)),
                "val": scores, "seconds": time.perf_counter() - t0}
        text = (f"val log loss net {scores['occupancy-net']['log_loss']:.4f} / features "
                f"{scores['cost-features']['log_loss']:.4f} / fill {scores['fill-rate']['log_loss']:.4f}")
        return state, 1, [line], text

    return harness.Plan(
        total=units, init=init, advance=advance, tree=lambda s: s,
        untree=lambda template, tree, meta: tree, meta=lambda s, done: {"unit": done},
        checkpoint_due=lambda done: True, step_key="unit", desc="occupancy", unit="unit",
        keep_checkpoints=cfg.keep_checkpoints, max_seconds=cfg.max_seconds, files=files)


def split_pairs(pairs, val_fraction: float):
    """``(train pairs, val pairs)``: the last ``ceil(val_fraction * len)`` (at least one, at most all but one) of
    ``pairs`` for validation."""
    n_val = min(max(1, int(np.ceil(val_fraction * len(pairs)))), len(pairs) - 1)
    return pairs[: len(pairs) - n_val], pairs[len(pairs) - n_val:]


def windows_of(cfg: OccupancyRunConfig, pairs, count: int, rng: np.random.Generator):
    """``(cells u8[N S, M, M], truth bool[N S, M, M])`` of ``count`` walks on ``pairs``."""
    from jaxnav.sim.bank import build_bank
    from jaxnav.training.dagger import draw_problems

    bank = build_bank([g for g, _ in pairs])
    problems = draw_problems(pairs, count, cfg.data.max_path_length, rng)
    cells, truth = collect(cfg.window, bank, problems.batch_on(bank), cfg.samples_per_walk, rng)
    m = cfg.window.size
    return cells.reshape(-1, m, m), truth.reshape(-1, m, m)


def model_files(run_dir: str | Path) -> tuple[Path, Path]:
    """Where a run's network and 5-weight baseline are written."""
    return Path(run_dir) / "models" / "occupancy.msgpack", Path(run_dir) / "models" / "features.msgpack"


def run(cfg: OccupancyRunConfig, out: str | Path, resume: bool = False, quiet: bool = False, log=None) -> dict:
    """Train the occupancy network as ``cfg`` says into run folder ``out``; returns the summary."""
    from jaxnav.training.dagger import training_pairs
    from jaxnav.training.runs import save_params

    log = log or (lambda msg: print(msg, file=sys.stderr))
    out = Path(out)
    harness.guard(out, resume)
    if resume and (out / "config.yaml").is_file():
        harness.check_compatible(config_lib.resolve_occupancy(out / "config.yaml"), cfg, RESUME_IGNORES, str(out))
    t0 = time.perf_counter()
    train_pairs, val_pairs = split_pairs(training_pairs(cfg.data, progress=not quiet), cfg.val_fraction)
    share = len(train_pairs) / (len(train_pairs) + len(val_pairs))
    rng = np.random.default_rng([cfg.seed, 0])
    train = windows_of(cfg, train_pairs, max(1, round(cfg.problems * share)), rng)
    val = windows_of(cfg, val_pairs, max(1, cfg.problems - round(cfg.problems * share)), rng)
    log(f"occupancy: {len(train[0])} training windows on {len(train_pairs)} maps, {len(val[0])} validation windows on "
        f"{len(val_pairs)} maps ({time.perf_counter() - t0:.1f} s); window {cfg.window.size}, receptive field "
        f"{cfg.occupancy.receptive_field} cells")
    plan = occupancy_plan(cfg, train, val, {"config.yaml": config_lib.to_yaml(cfg)})
    result = harness.train(plan, out, resume=resume, progress=not quiet, log=log)
    net_file, features_file = model_files(out)
    save_params(net_file, result.state["net"])
    save_params(features_file, result.state["features"])
    last = result.lines[-1] if result.lines else {}
    summary = {"name": cfg.name, "algo": "occupancy", "units": result.done, "updates": last.get("updates"),
               "weights": occ.num_weights(result.state["net"]), "receptive_field": cfg.occupancy.receptive_field,
               "features_theta": [float(x) for x in np.asarray(result.state["features"])],
               "train_windows": int(len(train[0])), "val_windows": int(len(val[0])),
               "fill_rate": float(np.asarray(train[1])[occ.unknown_mask(train[0])].mean()),
               "val": last.get("val"), "seconds": result.wall()}
    harness.write_summary(out, summary)
    return summary


__all__ = ["calibration", "collect", "model_files", "occupancy_plan", "predict", "report", "run", "split_pairs",
           "windows_along", "windows_of"]
