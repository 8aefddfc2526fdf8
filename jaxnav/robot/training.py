"""Training the robot's LSTM on trace datasets: sequences of 30 steps, seeded, one run folder.

The run folder holds ``config.yaml`` (the resolved config, ``task: robot``), ``metrics.jsonl``
(one line an epoch), ``checkpoints/`` (Orbax, every 10 epochs: ``--resume`` continues bitwise),
``summary.json`` (final and best accuracies, data sizes, seconds) and ``params.npz`` (the parameters of the
best validation epoch, or the final ones with ``train.keep: final``; written atomically). The host loop is
:func:`jaxnav.training.harness.train`'s.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxnav.errors import CheckpointUnreadable, ConfigError, JaxnavError
from jaxnav.robot import config as C
from jaxnav.robot import features as F
from jaxnav.robot import lidar
from jaxnav.robot import model as M
from jaxnav.robot.traces import Dataset, build_dataset, cached_dataset
from jaxnav.robot.world import World, load_movingai, office_floor
from jaxnav.training import harness, optim


class Sequences(NamedTuple):
    """A stream cut into ``S`` sequences of ``T`` steps."""

    x: np.ndarray  # f32[S, T, 12]
    y: np.ndarray  # i32[S, T]
    reset: np.ndarray  # bool[S, T]
    mask: np.ndarray  # bool[S, T] False on padding


def make_sequences(ds: Dataset, seq_len: int) -> Sequences:
    """Cut a dataset into sequences of ``seq_len`` (the last padded); each sequence starts a fresh carry."""
    n = int(ds.labels.shape[0])
    if n == 0:
        raise JaxnavError("empty dataset: nothing to train on")
    s = -(-n // seq_len)
    pad = s * seq_len - n
    x = np.concatenate([ds.states, np.zeros((pad, ds.states.shape[1]), np.float32)]).reshape(s, seq_len, -1)
    y = np.concatenate([ds.labels, np.zeros(pad, np.int32)]).reshape(s, seq_len)
    reset = np.concatenate([ds.trace_start, np.ones(pad, bool)]).reshape(s, seq_len).copy()
    reset[:, 0] = True
    mask = (np.arange(s * seq_len) < n).reshape(s, seq_len)
    return Sequences(x.astype(np.float32), y.astype(np.int32), reset, mask)


MIRROR_CLASS = np.array([0, 3, 4, 1, 2], np.int32)  # 0 deg, +45 <-> -45, +90 <-> -90


def mirror(ds: Dataset) -> Dataset:
    """``ds`` reflected left-right (a mirrored world): sections reversed, angles and heading negated, turns swapped."""
    x = ds.states.copy()
    x[:, F.SECTIONS] = ds.states[:, F.SECTIONS][:, ::-1]
    x[:, F.ANGLE] = -ds.states[:, F.ANGLE]
    x[:, F.HEADING] = -ds.states[:, F.HEADING]
    x[:, F.PREV_ACTION] = MIRROR_CLASS[ds.states[:, F.PREV_ACTION].astype(np.int32)]
    return Dataset(x, MIRROR_CLASS[ds.labels], ds.trace_start.copy())


def training_sequences(ds: Dataset, seq_len: int, windows: int = 1, mirrored: bool = False) -> Sequences:
    """Training sequences: ``ds`` cut ``windows`` times (cut w shifted by w x seq_len / windows steps), and mirrored."""
    cuts = []
    for d in (ds, mirror(ds)) if mirrored else (ds,):
        for w in range(windows):
            o = w * seq_len // windows
            if o < len(d.labels):
                cuts.append(make_sequences(Dataset(d.states[o:], d.labels[o:], d.trace_start[o:]), seq_len))
    return Sequences(*(np.concatenate(parts) for parts in zip(*cuts)))


def world_of(cfg: C.MapConfig) -> World:
    """The world a map config names."""
    if cfg.kind == "movingai":
        return load_movingai(cfg.path, cfg.resolution)
    return office_floor(cfg.seed, cfg.width_m, cfg.height_m, cfg.resolution, cfg.rooms_per_side,
                        furniture_per_room=cfg.furniture_per_room)


def scan_settings(cfg: C.RobotConfig) -> lidar.ScanSettings:
    """The scanner settings of a config."""
    return lidar.ScanSettings(resolution=cfg.map.resolution, max_range=cfg.scanner.max_range,
                              noise_std=cfg.scanner.noise_std, dropout=cfg.scanner.dropout)


_LATER_TEACHER = {"hidden_aim": "farthest", "perturb": 0.0, "goal_commit": 0.0,  # teacher fields added later
                  "tangent_clear": 1.0, "hidden_band": 0.0, "no_reversal": 0}


def datasets(cfg: C.RobotConfig) -> tuple[Dataset, Dataset]:
    """(train, val) datasets of a config (cached under ``data.cache_dir`` when set)."""
    world = world_of(cfg.map)
    out = []
    for samples, seed in ((cfg.data.train_samples, cfg.data.train_seed), (cfg.data.val_samples, cfg.data.val_seed)):
        teacher = {k: v for k, v in C.to_dict(cfg)["teacher"].items()
                   if not (k in _LATER_TEACHER and v == _LATER_TEACHER[k])}  # caches made before them still match
        key = {"v": 1, "map": C.to_dict(cfg)["map"], "scanner": C.to_dict(cfg)["scanner"],
               "teacher": teacher, "labels": C.to_dict(cfg)["labels"], "n": samples, "seed": seed}
        out.append(cached_dataset(cfg.data.cache_dir, key, lambda s=samples, z=seed: build_dataset(
            world, cfg.teacher, cfg.labels, scan_settings(cfg), s, z)))
    return out[0], out[1]


def scaling_of(cfg: C.RobotConfig) -> M.Scaling:
    """The model's input scaling."""
    return M.Scaling(cfg.model.range_cap, cfg.model.distance_cap, cfg.model.angle_gain, cfg.model.goal_section,
                     cfg.labels.goal_angle == "world")


def loss_and_stats(params, scaling: M.Scaling, l1: float, batch: Sequences, smoothing: float = 0.0):
    """(loss f32[], (summed nll, correct, count)) of a batch, masked; ``smoothing`` > 0: label smoothing in the loss."""
    logits = M.sequence_logits(params, scaling, batch.x, batch.reset)
    nll = optax.softmax_cross_entropy_with_integer_labels(logits, batch.y)
    m = batch.mask.astype(jnp.float32)
    count = jnp.maximum(m.sum(), 1.0)
    correct = ((jnp.argmax(logits, -1) == batch.y) * m).sum()
    reg = sum(jnp.abs(v).sum() for k, v in jax.tree_util.tree_leaves_with_path(params) if "w" in str(k[-1]))
    fit = nll
    if smoothing > 0:
        target = optax.smooth_labels(jax.nn.one_hot(batch.y, F.NUM_ACTIONS), smoothing)
        fit = optax.softmax_cross_entropy(logits, target)
    return (fit * m).sum() / count + l1 * reg, ((nll * m).sum(), correct, m.sum())


def noisy_inputs(key, x, noise: float):
    """f32[..., 12]: ``x`` with the section averages and the goal distance scaled by exp(``noise`` x N(0, 1)) each."""
    scale = jnp.exp(noise * jax.random.normal(key, x.shape[:-1] + (F.DISTANCE + 1,)))
    return x.at[..., :F.DISTANCE + 1].multiply(scale)


def weight_matrices(params):
    """bool pytree: True on the weight matrices (leaves named ``w*``), False on the biases: what decay touches."""
    return jax.tree_util.tree_map_with_path(lambda k, _: "w" in str(k[-1]), params)


def optimizer_spec(cfg: C.TrainConfig, steps: int = 1) -> optim.OptimizerSpec:
    """The optimizer of a train config (``steps`` updates in all, for the cosine schedule; built by
    :func:`jaxnav.training.optim.make_optimizer`)."""
    decay = cfg.weight_decay if cfg.optimizer == "adam" else 0.0
    return optim.OptimizerSpec(cfg.optimizer, cfg.learning_rate, cfg.schedule, steps, cfg.rho,
                               weight_decay=decay, decay_mask=weight_matrices if decay > 0 else None)


def turned_headings(key, x):
    """f32[S, T, 12]: ``x`` with each sequence's absolute heading turned by one random angle (the lab seen rotated)."""
    turn = jax.random.uniform(key, (x.shape[0], 1), minval=-jnp.pi, maxval=jnp.pi)
    return x.at[..., F.HEADING].set((x[..., F.HEADING] + turn + jnp.pi) % (2 * jnp.pi) - jnp.pi)


def train_programs(scaling: M.Scaling, optimizer, l1: float, batch_size: int, smoothing: float = 0.0,
                   noise: float = 0.0, members: int = 0, heading: bool = False):
    """(epoch(params, opt_state, key, seqs) -> (params, opt_state, stats), evaluate(params, seqs) -> stats), jitted.

    ``members`` K > 0: params and opt_state are K stacked networks trained side by side (each its own
    shuffle and noise); ``evaluate`` then scores their logit average.
    """

    def update(carry, batch_key):
        (params, opt_state), (batch, key) = carry, batch_key
        k_noise, k_turn = jax.random.split(key)
        if noise > 0:
            batch = batch._replace(x=noisy_inputs(k_noise, batch.x, noise))
        if heading:
            batch = batch._replace(x=turned_headings(k_turn, batch.x))
        (_, stats), grads = jax.value_and_grad(loss_and_stats, has_aux=True)(params, scaling, l1, batch, smoothing)
        upd, opt_state = optimizer.update(grads, opt_state, params)
        return (optax.apply_updates(params, upd), opt_state), stats

    def epoch(params, opt_state, key, seqs: Sequences):
        s = seqs.y.shape[0]
        nb = max(s // batch_size, 1)
        bs = min(batch_size, s)
        k_noise = jax.random.fold_in(key, 1)  # the shuffle keeps ``key`` itself, as before the augments
        order = jax.random.permutation(key, s)[: nb * bs].reshape(nb, bs)
        batches = jax.tree_util.tree_map(lambda a: a[order], seqs)
        (params, opt_state), stats = jax.lax.scan(update, (params, opt_state),
                                                  (batches, jax.random.split(k_noise, nb)))
        return params, opt_state, jax.tree_util.tree_map(jnp.sum, stats)

    def evaluate(params, seqs: Sequences):
        return loss_and_stats(params, scaling, 0.0, seqs)[1]

    if members:
        def stacked(params, opt_state, key, seqs):
            p, o, st = jax.vmap(epoch, in_axes=(0, 0, 0, None))(params, opt_state, jax.random.split(key, members),
                                                                 seqs)
            return p, o, jax.tree_util.tree_map(jnp.mean, st)
        return jax.jit(stacked), jax.jit(evaluate)
    return jax.jit(epoch), jax.jit(evaluate)


def _rates(stats) -> tuple[float, float]:
    nll, correct, count = (float(v) for v in stats)
    return nll / max(count, 1.0), correct / max(count, 1.0)


class Progress(NamedTuple):
    """The robot run's state between epochs."""

    params: Any
    opt_state: Any
    best_params: Any  # the parameters of the best validation epoch so far (the initial ones before the first)
    best: tuple[float, int]  # (val accuracy, epoch) of that epoch; (-1, 0) before the first


CHECKPOINT_EVERY = 10  # epochs between checkpoints (and after the last)
RESUME_IGNORES = ("data.cache_dir", "eval")  # what a resumed robot run may change (no parameter depends on it)


def robot_plan(cfg: C.RobotConfig, tr: Sequences, va: Sequences, steps: int, t0: float) -> harness.Plan:
    """The harness plan of the robot's epochs: a checkpoint every :data:`CHECKPOINT_EVERY` epochs and after the last."""
    scaling = scaling_of(cfg)
    optimizer = optim.make_optimizer(optimizer_spec(cfg.train, steps))
    k_init, k_epochs = jax.random.split(jax.random.key(cfg.seed))
    k = cfg.train.ensemble if cfg.train.ensemble > 1 else 0
    epoch, evaluate = train_programs(scaling, optimizer, cfg.train.l1, cfg.train.batch_size,
                                     cfg.train.label_smoothing, cfg.train.input_noise, k, cfg.train.heading_jitter)
    tr_dev, va_dev = jax.tree_util.tree_map(jnp.asarray, tr), jax.tree_util.tree_map(jnp.asarray, va)

    def init() -> Progress:
        if k:
            params = jax.tree_util.tree_map(lambda *a: jnp.stack(a),
                                            *[M.init_params(kk, cfg.model.hidden, M.input_size(scaling))
                                              for kk in jax.random.split(k_init, k)])
            return Progress(params, jax.vmap(optimizer.init)(params), params, (-1.0, 0))
        params = M.init_params(k_init, cfg.model.hidden, M.input_size(scaling))
        return Progress(params, optimizer.init(params), params, (-1.0, 0))

    def advance(p: Progress, done: int, wall):
        params, opt_state, st = epoch(p.params, p.opt_state, jax.random.fold_in(k_epochs, done), tr_dev)
        tl, ta = _rates(st)
        vl, vacc = _rates(evaluate(params, va_dev))
        rec = {"epoch": done + 1, "train_loss": tl, "train_accuracy": ta, "val_loss": vl, "val_accuracy": vacc,
               "seconds": time.perf_counter() - t0}
        best_params, best = p.best_params, p.best
        if vacc > best[0]:
            best, best_params = (vacc, done + 1), jax.device_get(params)
        return Progress(params, opt_state, best_params, best), 1, [rec], f"val_acc={vacc:.3f}"

    def check(meta: dict, where: str) -> None:
        try:
            saved = C.from_dict(meta["config"])
        except (ConfigError, KeyError, TypeError) as err:
            raise CheckpointUnreadable(f"{where}: checkpoint metadata unreadable: {err}") from None
        harness.check_compatible(saved, cfg, RESUME_IGNORES, where)

    def untree(p: Progress, tree: dict, meta: dict) -> Progress:
        return Progress(tree["params"], tree["opt_state"], tree["best_params"],
                        (float(meta["best"][0]), int(meta["best"][1])))

    return harness.Plan(
        total=cfg.train.epochs, init=init, advance=advance,
        tree=lambda p: {"params": p.params, "opt_state": p.opt_state, "best_params": p.best_params}, untree=untree,
        meta=lambda p, done: {"config": C.to_dict(cfg), "best": list(p.best)},
        checkpoint_due=lambda done: done % CHECKPOINT_EVERY == 0 or done == cfg.train.epochs, step_key="epoch",
        desc="epochs", unit="epoch", keep_checkpoints=2, check=check, files={"config.yaml": C.to_yaml(cfg)})


def run(cfg: C.RobotConfig, out: str | Path, progress: bool = True, log=print, resume: bool = False) -> dict:
    """Build the data, train (:func:`robot_plan` through :func:`jaxnav.training.harness.train`), and write the
    run folder ``out``; the summary dict."""
    out = Path(out)
    harness.guard(out, resume)
    t0 = time.perf_counter()
    train_ds, val_ds = datasets(cfg)
    t_data = time.perf_counter() - t0
    log(f"data: {len(train_ds.labels)} training and {len(val_ds.labels)} validation samples "
        f"({t_data:.1f} s); label counts {np.bincount(train_ds.labels, minlength=5).tolist()}")
    tr = training_sequences(train_ds, cfg.train.seq_len, cfg.train.windows, cfg.train.augment == "mirror")
    va = make_sequences(val_ds, cfg.train.seq_len)
    steps = cfg.train.epochs * max(tr.y.shape[0] // cfg.train.batch_size, 1)
    t1 = time.perf_counter()
    result = harness.train(robot_plan(cfg, tr, va, steps, t0), out, resume=resume, progress=progress, log=log)
    records, best = result.lines, result.state.best
    kept = result.state.best_params if cfg.train.keep == "best" else result.state.params
    M.save_params(out / "params.npz", kept)
    last = records[-1]
    kept_rec = records[best[1] - 1] if cfg.train.keep == "best" else last
    summary = {"task": "robot", "name": cfg.name, "train_samples": len(train_ds.labels),
               "val_samples": len(val_ds.labels), "epochs": cfg.train.epochs,
               "kept": cfg.train.keep, "kept_epoch": kept_rec["epoch"],
               "train_accuracy": kept_rec["train_accuracy"], "val_accuracy": kept_rec["val_accuracy"],
               "val_loss": kept_rec["val_loss"], "final_val_accuracy": last["val_accuracy"],
               "final_train_accuracy": last["train_accuracy"], "best_val_accuracy": best[0], "best_epoch": best[1],
               "data_seconds": t_data, "train_seconds": time.perf_counter() - t1,
               "seconds": time.perf_counter() - t0,
               "label_counts": np.bincount(train_ds.labels, minlength=5).tolist()}
    harness.write_summary(out, summary)
    return summary


def load_run(run_dir: str | Path) -> tuple[C.RobotConfig, dict]:
    """(config, params) of a robot run folder; JaxnavError naming the missing file."""
    run_dir = Path(run_dir)
    for name in ("config.yaml", "params.npz"):
        if not (run_dir / name).is_file():
            raise JaxnavError(f"{run_dir}: no {name}: not a finished robot run")
    cfg = C.load(run_dir / "config.yaml")
    return cfg, M.load_params(run_dir / "params.npz")


def accuracy_line(summary: dict) -> str:
    """A one-line account of a run's accuracy."""
    return (f"validation accuracy {summary['val_accuracy']:.4f} (kept: {summary['kept']}, "
            f"epoch {summary['kept_epoch']}; "
            f"final epoch {summary['final_val_accuracy']:.4f}), training {summary['train_accuracy']:.4f}, "
            f"{summary['train_samples']} / "
            f"{summary['val_samples']} samples, {summary['seconds']:.1f} s")

