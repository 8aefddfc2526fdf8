"""Supervised training on A* step streams (Table II); the command is :mod:`jaxnav.train`.

The library half is pure functions of plain values: a step stream becomes fixed
:class:`Sequences` of ``seq_len`` steps (:func:`make_sequences`); a ``forward(params, obs, reset)`` runs a model
along a batch of sequences, resetting the carry wherever a path starts (the fused
:func:`jaxnav.agents.networks.sequence_logits` for training, :func:`policy_forward` stepping any
policy as the reference); :func:`update`
is one optimizer step over a batch of sequences; :func:`train_epoch` is a ``lax.scan`` of
updates over a shuffled epoch; :func:`eval_stats` gives loss and accuracy. The caller jits
(:func:`make_programs`), once per model.

The entry point half (:func:`run`) reads the typed config, builds or loads the datasets and hands
:func:`supervised_plan` (the models of the config one after the other, the first, the headline, first) to the
one host loop, :func:`jaxnav.training.harness.train` (checkpoints, resume, metrics, progress bar); then the
DAgger rounds and the run folder (its format: ``docs/run-folder.md``; read back by
:func:`jaxnav.training.runs.load_run`).

Randomness: ``key = PRNGKey(train.seed)`` is split once into ``key_init`` (model ``i`` gets
``fold_in(key_init, i)``) and ``key_shuffle`` (epoch ``e`` shuffles with
``fold_in(key_shuffle, e)``), so a resumed run replays exactly the epochs it missed.
"""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxnav.agents import planner as planner_lib
from jaxnav.agents.config import ModelConfig, is_planner
from jaxnav.agents.networks import init_params, param_count, sequence_logits
from jaxnav.errors import ConfigError, InputError, JaxnavError
from jaxnav.sim import rules as env_lib
from jaxnav.sim.policy import Policy, restart_where
from jaxnav.sim.sensing import OBS_SIZE
from jaxnav.training import checkpoint as ckpt
from jaxnav.training import config as config_lib
from jaxnav.training import harness, optim
from jaxnav.training.config import Config
from jaxnav.training.runs import model_file, save_params

PAPER_TABLE_III = {
    "lstm": {"params": 1256, "train_loss": 0.3208, "train_accuracy": 0.8997, "val_accuracy": 0.8860},
    "mlp": {"params": 13768, "train_loss": 0.2276, "train_accuracy": 0.9208, "val_accuracy": 0.8843},
}

# ---------------------------------------------------------------------------- sequences


class Sequences(NamedTuple):
    """A step stream cut into ``S`` sequences of ``T`` steps (host or device arrays)."""

    obs: Any  # f32[S, T, 11] raw observations
    action: Any  # i32[S, T] label moves
    reset: Any  # bool[S, T] True where the carry restarts: a path start, and t = 0
    mask: Any  # bool[S, T] False on the padding after the stream's end


def aligned_layout(path_start: np.ndarray, seq_len: int) -> np.ndarray:
    """i64[N]: where each step of a stream goes when whole paths are packed into ``seq_len``-step sequences.

    Paths are taken in order; a path that does not fit in what is left of the current sequence starts the
    next one (the rest is padding); a path longer than ``seq_len`` starts a fresh sequence and is cut there.
    """
    path_start = np.asarray(path_start, bool).copy()
    n = int(path_start.shape[0])
    path_start[:1] = True
    starts = np.flatnonzero(path_start)
    lengths = np.diff(np.append(starts, n))
    where = np.empty(n, np.int64)
    fill = 0  # the next free slot
    for s, length in zip(starts.tolist(), lengths.tolist()):
        used = fill % seq_len
        if used and used + length > seq_len:
            fill += seq_len - used
        where[s : s + length] = fill + np.arange(length)
        fill += length
    return where


def make_sequences(obs: np.ndarray, action: np.ndarray, path_start: np.ndarray, seq_len: int,
                   align_paths: bool = False) -> Sequences:
    """Cut a stream (``obs`` f32[N, 11], ``action`` i32[N], ``path_start`` bool[N]) into sequences.

    The last sequence is padded (mask False). Every sequence's first step resets the carry,
    whether or not a path starts there (truncated back-propagation through time). With ``align_paths``
    the paths are packed whole (:func:`aligned_layout`; padding between them, mask False, carry reset).
    """
    obs = np.asarray(obs, np.float32)
    action = np.asarray(action, np.int32)
    path_start = np.asarray(path_start, bool)
    n = int(action.shape[0])
    if n == 0:
        raise JaxnavError("empty step stream: nothing to train on")
    if obs.shape != (n, 11) or path_start.shape != (n,):
        raise InputError(f"stream shapes disagree: obs {obs.shape}, action {action.shape}, "
                         f"path_start {path_start.shape}")
    if align_paths:
        where = aligned_layout(path_start, seq_len)
        total = -(-int(where[-1] + 1) // seq_len) * seq_len
        full_obs = np.zeros((total, 11), np.float32)
        full_action = np.zeros(total, np.int32)
        reset = np.ones(total, bool)
        valid = np.zeros(total, bool)
        full_obs[where], full_action[where], reset[where], valid[where] = obs, action, path_start, True
        reset = reset.reshape(-1, seq_len).copy()
        reset[:, 0] = True
        return Sequences(full_obs.reshape(-1, seq_len, 11), full_action.reshape(-1, seq_len), reset,
                         valid.reshape(-1, seq_len))
    s = -(-n // seq_len)
    pad = s * seq_len - n
    obs = np.concatenate([obs, np.zeros((pad, 11), np.float32)])
    action = np.concatenate([action, np.zeros(pad, np.int32)])
    reset = np.concatenate([path_start, np.ones(pad, bool)])
    mask = np.arange(s * seq_len) < n
    reset = reset.reshape(s, seq_len).copy()
    reset[:, 0] = True
    return Sequences(obs.reshape(s, seq_len, 11), action.reshape(s, seq_len), reset, mask.reshape(s, seq_len))


# ---------------------------------------------------------------------------- forward, loss


TEACHER_FORCED_KEY = np.zeros(2, np.uint32)  # the policy key of teacher-forced steps (the networks ignore it)


def _is_memoryless(policy: Policy) -> bool:
    return not jax.tree_util.tree_leaves(policy.init_carry())


def policy_sequence_logits(policy: Policy, params, obs, reset):
    """f32[T, 8]: a policy stepped along one sequence (``obs`` f32[T, 11], ``reset`` bool[T]).

    The carry is put back to ``policy.init_carry()`` before every step where ``reset`` is
    True, so a path starting mid-sequence sees exactly what a fresh start would. Works for
    any :class:`Policy`; the obvious reference for :func:`jaxnav.agents.networks.sequence_logits`.
    A memoryless policy is mapped over the steps instead of scanned.
    """
    init = policy.init_carry()
    if _is_memoryless(policy):
        return jax.vmap(lambda o: policy.apply(params, init, o, TEACHER_FORCED_KEY)[1])(obs)

    def step(carry, x):
        o, r = x
        carry = restart_where(r, init, carry)
        carry, logits = policy.apply(params, carry, o, TEACHER_FORCED_KEY)
        return carry, logits

    _, logits = jax.lax.scan(step, init, (obs, reset))
    return logits


def policy_forward(policy: Policy) -> Callable:
    """A ``forward(params, obs f32[B, T, 11], reset bool[B, T]) -> f32[B, T, 8]`` stepping ``policy``."""

    def forward(params, obs, reset):
        return jax.vmap(policy_sequence_logits, in_axes=(None, None, 0, 0))(policy, params, obs, reset)

    return forward


def model_forward(model_cfg: ModelConfig) -> Callable:
    """The fused ``forward`` of a model (:func:`jaxnav.agents.networks.sequence_logits`): the training path."""
    return functools.partial(sequence_logits, model_cfg)


def masked_forward(forward: Callable) -> Callable:
    """``forward`` whose logits are :func:`jaxnav.sim.rules.mask_own_moves`-ed: the loss and accuracy of ``train.loss:
    masked`` (cross-entropy over the moves the raw ``obs`` f32[..., 11] proves legal only; an illegal move's logit has
    no effect and gets no gradient). The same rule as an agent's own safety when it acts (``ModelConfig.safe_moves``).
    """

    def masked(params, obs, reset):
        return env_lib.mask_own_moves(forward(params, obs, reset), obs)

    return masked


class Stats(NamedTuple):
    """Sums over the valid steps of a batch: cross-entropy, correct predictions, steps."""

    loss_sum: Any  # f32[]
    correct: Any  # f32[]
    count: Any  # f32[]


def batch_stats(forward: Callable, params, seqs: Sequences) -> Stats:
    """Cross-entropy and accuracy sums of ``forward`` with ``params`` on ``seqs`` (padding excluded)."""
    logits = forward(params, seqs.obs, seqs.reset)
    ce = optax.softmax_cross_entropy_with_integer_labels(logits, seqs.action)
    mask = seqs.mask.astype(jnp.float32)
    correct = (jnp.argmax(logits, axis=-1) == seqs.action).astype(jnp.float32)
    return Stats(jnp.sum(ce * mask), jnp.sum(correct * mask), jnp.sum(mask))


def l1_norm(params):
    """f32[]: the sum of absolute values of every parameter."""
    return sum(jnp.sum(jnp.abs(leaf)) for leaf in jax.tree_util.tree_leaves(params))


def loss_fn(forward: Callable, l1: float, params, seqs: Sequences):
    """Mean cross-entropy over valid steps plus ``l1 * |params|_1``; aux: the :class:`Stats`."""
    stats = batch_stats(forward, params, seqs)
    loss = stats.loss_sum / jnp.maximum(stats.count, 1.0) + l1 * l1_norm(params)
    return loss, stats


# ---------------------------------------------------------------------------- optimizer, update, epoch


def optimizer_spec(t: config_lib.TrainConfig, total_updates: int) -> optim.OptimizerSpec:
    """The supervised epochs' optimizer (built by :func:`jaxnav.training.optim.make_optimizer`): ``adadelta``
    (Table II: lr 0.1, rho 0.95; ``adadelta_eps``) or ``adam`` (optax's own epsilon), the schedule spanning
    ``total_updates``."""
    eps = t.adadelta_eps if t.optimizer == "adadelta" else None
    return optim.OptimizerSpec(t.optimizer, t.learning_rate, t.schedule, total_updates, t.rho, eps)


def dagger_optimizer_spec(t: config_lib.TrainConfig, d: config_lib.DaggerConfig,
                          total_updates: int) -> optim.OptimizerSpec:
    """A DAgger round's optimizer: Adam at ``dagger.learning_rate`` (optax's epsilon), cosine-decayed over the
    round's ``total_updates``."""
    return optim.OptimizerSpec("adam", d.learning_rate, "cosine", total_updates, t.rho)


class TrainState(NamedTuple):
    """One model's parameters and optimizer state."""

    params: Any
    opt_state: Any


def update(forward: Callable, optimizer, l1: float, state: TrainState, seqs: Sequences) -> tuple[TrainState, Stats]:
    """One optimizer step on a batch of sequences (``seqs`` arrays [B, T, ...])."""
    grads, stats = jax.grad(functools.partial(loss_fn, forward, l1), has_aux=True)(state.params, seqs)
    updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
    return TrainState(optax.apply_updates(state.params, updates), opt_state), stats


def epoch_batches(key, seqs: Sequences, batch_size: int) -> Sequences:
    """The sequences shuffled by ``key`` and grouped [num_batches, B, T, ...] (the remainder dropped)."""
    s = seqs.action.shape[0]
    nb = s // batch_size
    order = jax.random.permutation(key, s)[: nb * batch_size]
    return jax.tree_util.tree_map(lambda a: a[order].reshape(nb, batch_size, *a.shape[1:]), seqs)


def train_epoch(forward: Callable, optimizer, l1: float, batch_size: int,
                state: TrainState, key, seqs: Sequences) -> tuple[TrainState, Stats]:
    """One epoch: ``lax.scan`` of :func:`update` over shuffled batches; Stats summed over the epoch."""
    batches = epoch_batches(key, seqs, batch_size)
    state, stats = jax.lax.scan(functools.partial(update, forward, optimizer, l1), state, batches)
    return state, jax.tree_util.tree_map(jnp.sum, stats)


def eval_stats(forward: Callable, params, seqs: Sequences) -> Stats:
    """Cross-entropy and accuracy sums of ``params`` over all of ``seqs``."""
    return batch_stats(forward, params, seqs)


def loss_accuracy(stats: Stats) -> tuple[float, float]:
    """(mean loss, accuracy) of summed :class:`Stats`."""
    count = max(float(stats.count), 1.0)
    return float(stats.loss_sum) / count, float(stats.correct) / count


class Programs(NamedTuple):
    """The jitted programs of one model."""

    epoch: Callable  # (TrainState, key, Sequences) -> (TrainState, Stats)
    eval_stats: Callable  # (params, Sequences) -> Stats


def make_programs(forward: Callable, optimizer, l1: float, batch_size: int) -> Programs:
    """jit :func:`train_epoch` and :func:`eval_stats` for one model (the edge where jit is applied)."""
    epoch = jax.jit(functools.partial(train_epoch, forward, optimizer, l1, batch_size))
    return Programs(epoch=epoch, eval_stats=jax.jit(functools.partial(eval_stats, forward)))


FEATURE_CHUNK = 512  # sequences per jitted pass of with_features


@functools.cache
def _features_program(model_cfg: ModelConfig):
    return jax.jit(functools.partial(planner_lib.sequence_features, model_cfg.window, model_cfg.field_scale))


def with_features(model_cfg: ModelConfig, seqs: Sequences) -> Sequences:
    """``seqs`` with a planner kind's features (:func:`jaxnav.agents.planner.sequence_features`) appended to its
    observations, f32[S, T, 11 + 8], computed once (they are a fixed function of the observations and resets), so
    each epoch's forward pass reads them instead of rerunning the window and its field
    (:func:`jaxnav.agents.networks.sequence_logits` takes either width). Other kinds: ``seqs`` unchanged."""
    if not is_planner(model_cfg) or seqs.obs.shape[-1] != OBS_SIZE:
        return seqs
    run = _features_program(model_cfg)
    parts = [run(seqs.obs[i: i + FEATURE_CHUNK], seqs.reset[i: i + FEATURE_CHUNK])
             for i in range(0, int(seqs.obs.shape[0]), FEATURE_CHUNK)]
    return seqs._replace(obs=jnp.concatenate([jnp.asarray(seqs.obs, jnp.float32), jnp.concatenate(parts)], axis=-1))


def featured_programs(model_cfg: ModelConfig, programs: Programs) -> Programs:
    """``programs`` taking plain :class:`Sequences` for a planner kind too: each new ``Sequences`` object gets its
    features once (:func:`with_features`; the last few kept by identity), then the jitted program runs."""
    if not is_planner(model_cfg):
        return programs
    cache: dict[int, tuple[Sequences, Sequences]] = {}

    def featured(seqs: Sequences) -> Sequences:
        hit = cache.get(id(seqs))
        if hit is None or hit[0] is not seqs:
            if len(cache) >= 4:
                cache.pop(next(iter(cache)))
            hit = cache[id(seqs)] = (seqs, with_features(model_cfg, seqs))
        return hit[1]

    return Programs(epoch=lambda state, key, seqs: programs.epoch(state, key, featured(seqs)),
                    eval_stats=lambda params, seqs: programs.eval_stats(params, featured(seqs)))


@functools.lru_cache(maxsize=32)
def programs_for(model_cfg: ModelConfig, opt: optim.OptimizerSpec, l1: float,
                 batch_size: int, loss: str = "full") -> tuple[Programs, Callable]:
    """``(programs, init)`` of one model, cached on plain settings so repeated runs in one process
    (tests, notebooks, resume) reuse the compiled code; ``init(key) -> TrainState`` is jitted.
    ``loss``: ``full`` (cross-entropy over all 8 moves) or ``masked`` (:func:`masked_forward`)."""
    optimizer = optim.make_optimizer(opt)
    init = jax.jit(functools.partial(init_state, model_cfg, optimizer))
    forward = model_forward(model_cfg)
    if loss == "masked":
        forward = masked_forward(forward)
    return featured_programs(model_cfg, make_programs(forward, optimizer, l1, batch_size)), init


def init_state(model_cfg: ModelConfig, optimizer, key) -> TrainState:
    """Fresh parameters and optimizer state of one model."""
    params = init_params(model_cfg, key)
    return TrainState(params, optimizer.init(params))


# ---------------------------------------------------------------------------- datasets


class Streams(NamedTuple):
    """Training and validation step streams (any objects with ``obs``, ``action``, ``path_start``)."""

    train: Any
    val: Any


def load_streams(data, progress: bool = True) -> Streams:
    """Build or load the Table I datasets of ``data`` (:class:`jaxnav.training.config.DataConfig`)."""
    from jaxnav.data import streams

    maps = data.maps
    if data.mix is not None:
        from jaxnav.maps.mixture import mixture_maps

        maps = mixture_maps(data.mix, data.mix_size, data.cache_dir, progress=progress)
    built = streams.build_datasets(maps=maps, cache_dir=data.cache_dir, label=data.label,
                                   train_steps=data.train_steps, val_steps=data.val_steps,
                                   max_path_length=data.max_path_length, seed=data.seed, progress=progress)
    return Streams(built.train, built.val)


# ---------------------------------------------------------------------------- the training run


def default_out(cfg: Config) -> Path:
    """``runs/<name>-<timestamp>``."""
    return harness.default_out(cfg.name)


# Fields that may differ between a checkpoint and the config resuming it (they change no parameter).
RESUME_IGNORES = ("data.cache_dir", "train.checkpoint_every", "train.keep_checkpoints", "train.target_accuracy",
                  "dagger")  # the DAgger rounds run after the checkpointed epochs: a finished run can take them on


def check_compatible(saved: Config, current: Config, where: str) -> None:
    """Raise JaxnavError naming both values when a checkpoint's config cannot be resumed by ``current``."""
    harness.check_compatible(saved, current, RESUME_IGNORES, where)


class Progress(NamedTuple):
    """The supervised run's state between epochs: every model's TrainState and the host-side clocks."""

    states: dict[str, TrainState]
    seconds: dict[str, float]  # per model: its own training seconds
    reached: dict[str, float | None]  # per model: the run's wall seconds when val accuracy first reached the target


def _state_tree(states: dict[str, TrainState]) -> dict:
    return {k: {"params": s.params, "opt_state": s.opt_state} for k, s in states.items()}


def _from_tree(tree: dict) -> dict[str, TrainState]:
    return {k: TrainState(v["params"], v["opt_state"]) for k, v in tree.items()}


def supervised_plan(cfg: Config, programs: dict[str, Programs], inits: dict[str, Callable], train_seqs: Sequences,
                    val_seqs: Sequences, rounds: DaggerRounds | None = None) -> harness.Plan:
    """The harness plan of the supervised epochs: unit ``k`` (0-based) is model ``k // epochs``'s epoch
    ``k % epochs``; checkpoints every ``train.checkpoint_every`` epochs and after each model's last. ``rounds``:
    the DAgger rounds, the units after those (never checkpointed)."""
    t = cfg.train
    key_init, key_shuffle = jax.random.split(jax.random.key(t.seed))
    models = list(cfg.models)

    def init() -> Progress:
        states = {m.model_key: inits[m.model_key](jax.random.fold_in(key_init, i)) for i, m in enumerate(models)}
        return Progress(states, {m.model_key: 0.0 for m in models}, {m.model_key: None for m in models})

    def advance(p: Progress, done: int, wall: Callable[[], float]):
        if done >= len(models) * t.epochs:
            return rounds.advance(p, done, wall)
        m, epoch = models[done // t.epochs], done % t.epochs
        name = m.model_key
        tic = time.perf_counter()
        state, train_stats = programs[name].epoch(p.states[name], jax.random.fold_in(key_shuffle, epoch), train_seqs)
        val_stats = programs[name].eval_stats(state.params, val_seqs)
        train_loss, train_acc = loss_accuracy(train_stats)
        val_loss, val_acc = loss_accuracy(val_stats)
        seconds = {**p.seconds, name: p.seconds[name] + time.perf_counter() - tic}
        reached = dict(p.reached)
        if reached[name] is None and val_acc >= t.target_accuracy:
            reached[name] = wall()
        line = {"model": name, "epoch": epoch + 1, "step": done + 1, "train_loss": train_loss,
                "train_accuracy": train_acc, "val_loss": val_loss, "val_accuracy": val_acc,
                "seconds": seconds[name], "wall_seconds": wall()}
        text = f"{name} loss {train_loss:.4f} acc {train_acc:.4f} val {val_acc:.4f}"
        return Progress({**p.states, name: state}, seconds, reached), 1, [line], text

    def check(meta: dict, where: str) -> None:
        try:
            saved_cfg = config_lib.from_dict(meta["config"])
        except (ConfigError, KeyError, TypeError) as err:
            raise ckpt.CheckpointUnreadable(f"{where}: checkpoint metadata unreadable: {err}") from None
        check_compatible(saved_cfg, cfg, where)

    def untree(p: Progress, tree, meta: dict) -> Progress:
        return Progress(_from_tree(tree), {k: float(v) for k, v in meta["seconds"].items()}, dict(meta["reached"]))

    def due(done: int) -> bool:
        if done > len(models) * t.epochs:  # a DAgger round
            return False
        epoch = (done - 1) % t.epochs + 1
        return epoch % t.checkpoint_every == 0 or epoch == t.epochs

    return harness.Plan(
        total=len(models) * t.epochs + (rounds.units if rounds is not None else 0), init=init, advance=advance,
        tree=lambda p: _state_tree(p.states),
        untree=untree, meta=lambda p, done: {"config": config_lib.to_dict(cfg), "step": done, "seconds": p.seconds,
                                             "reached": p.reached},
        checkpoint_due=due, step_key="step", desc="training", unit="epoch", keep_checkpoints=t.keep_checkpoints,
        check=check, files={"config.yaml": config_lib.to_yaml(cfg)})


def run(cfg: Config, out: str | Path, resume: bool = False, streams: Streams | None = None,
        progress: bool = True, log: Callable[[str], None] | None = None) -> dict:
    """Train every model of ``cfg`` into run folder ``out``, one after the other; returns the summary.

    ``streams`` (else built from ``cfg.data``); ``resume``: continue from the last complete
    checkpoint in ``out`` (a fresh start when there is none). Checkpoint steps count epochs
    over all models: model ``i``'s epoch ``e`` (1-based) is step ``i * train.epochs + e``.
    """
    log = log or (lambda msg: print(msg, file=sys.stderr))
    out = Path(out)
    t = cfg.train
    harness.guard(out, resume)
    if streams is None:
        streams = load_streams(cfg.data, progress)
    train_seqs = jax.device_put(make_sequences(streams.train.obs, streams.train.action, streams.train.path_start,
                                               t.seq_len, t.align_paths))
    val_seqs = jax.device_put(make_sequences(streams.val.obs, streams.val.action, streams.val.path_start, t.seq_len))
    num_train = int(train_seqs.action.shape[0])
    if num_train < t.batch_size:
        raise ConfigError(f"train.batch_size = {t.batch_size}: more than the {num_train} training sequences "
                          f"of {t.seq_len} steps")
    opt = optimizer_spec(t, (num_train // t.batch_size) * t.epochs)
    compiled = {m.model_key: programs_for(m, opt, t.l1, t.batch_size, t.loss) for m in cfg.models}
    programs = {k: p for k, (p, _) in compiled.items()}
    rounds = DaggerRounds(cfg, streams, val_seqs, log) if cfg.dagger.rounds > 0 else None
    plan = supervised_plan(cfg, programs, {k: i for k, (_, i) in compiled.items()}, train_seqs, val_seqs, rounds)
    result = harness.train(plan, out, resume=resume, progress=progress, log=log)
    return finish(cfg, out, result.state.states, programs, train_seqs, val_seqs, result.state.seconds,
                  result.state.reached, result.wall(), rounds.info if rounds is not None else None)


class DaggerRounds:
    """The DAgger rounds after the supervised epochs as harness units (:mod:`jaxnav.training.dagger`): model ``i``'s
    round ``r`` (1-based) is ``dagger.epochs`` epochs at units ``S + ((i * rounds) + r - 1) * dagger.epochs`` on,
    ``S`` = the supervised epochs of every model. Host-side and never checkpointed: a resumed run repeats the
    rounds from the supervised end (a finished run can take them on: ``dagger`` is a resume-ignored section)."""

    def __init__(self, cfg: Config, streams: Streams, val_seqs: Sequences, log: Callable[[str], None]):
        self.cfg, self.val_seqs, self.log = cfg, val_seqs, log
        self.first = len(cfg.models) * cfg.train.epochs  # the first DAgger unit
        self.units = len(cfg.models) * cfg.dagger.rounds * cfg.dagger.epochs
        self.base = streams.train
        self.key_shuffle = jax.random.fold_in(jax.random.key(cfg.train.seed), 7919)
        self.pairs = None  # the training maps, loaded at the first round
        self.cache: dict = {}
        self.extra: dict = {}  # model -> the DAgger steps aggregated so far
        self.info: dict = {m.model_key: {"rounds": [], "seconds": 0.0} for m in cfg.models}
        self.collect_seconds: dict = {m.model_key: 0.0 for m in cfg.models}

    def advance(self, p: Progress, done: int, wall: Callable[[], float]):
        """The next round from unit ``done``: ``(progress, dagger.epochs, metric lines, bar text)``."""
        from jaxnav.training import dagger

        cfg, t, d = self.cfg, self.cfg.train, self.cfg.dagger
        k = (done - self.first) // d.epochs
        i, round_number = k // d.rounds, k % d.rounds + 1
        m = cfg.models[i]
        name = m.model_key
        tic = time.perf_counter()
        if self.pairs is None:
            self.pairs = dagger.training_pairs(cfg.data)
            self.base = dagger.Steps(np.asarray(self.base.obs), np.asarray(self.base.action),
                                     np.asarray(self.base.path_start))
        seconds = dict(p.seconds)
        lines: list[dict] = []

        def train_epochs(state, steps, round_number):
            seqs = jax.device_put(make_sequences(steps.obs, steps.action, steps.path_start, t.seq_len,
                                                 t.align_paths))
            nb = int(seqs.action.shape[0]) // t.batch_size
            opt = dagger_optimizer_spec(t, d, nb * d.epochs)
            programs, _ = programs_for(m, opt, t.l1, t.batch_size, t.loss)
            state = TrainState(state.params, optim.make_optimizer(opt).init(state.params))
            for epoch in range(d.epochs):
                tic_epoch = time.perf_counter()
                key = jax.random.fold_in(jax.random.fold_in(self.key_shuffle, i), round_number * 10_000 + epoch)
                state, train_stats = programs.epoch(state, key, seqs)
                val_loss, val_acc = loss_accuracy(programs.eval_stats(state.params, self.val_seqs))
                train_loss, train_acc = loss_accuracy(train_stats)
                seconds[name] += time.perf_counter() - tic_epoch
                lines.append({"model": name, "dagger_round": round_number, "epoch": epoch + 1,
                              "step": done + len(lines) + 1, "train_loss": train_loss, "train_accuracy": train_acc,
                              "val_loss": val_loss, "val_accuracy": val_acc, "seconds": seconds[name],
                              "wall_seconds": wall()})
            return state, {"train_accuracy": train_acc, "val_accuracy": val_acc}

        state, self.extra[name], info = dagger.run_round(
            cfg, m, p.states[name], self.base, self.extra.get(name, dagger.empty_steps()), self.pairs, round_number,
            train_epochs, lambda msg: self.log(f"{name}: {msg}"), self.cache)
        self.info[name]["rounds"].append(info)
        self.info[name]["seconds"] += time.perf_counter() - tic
        self.collect_seconds[name] += info["collect_seconds"]
        if round_number == d.rounds:  # the model's collection time joins its training seconds at its end
            seconds[name] += self.collect_seconds[name]
        text = f"{name} dagger round {round_number} val {info['val_accuracy']:.4f}"
        return p._replace(states={**p.states, name: state}, seconds=seconds), d.epochs, lines, text


def finish(cfg: Config, out: Path, states: dict[str, TrainState], programs: dict[str, Programs],
           train_seqs: Sequences, val_seqs: Sequences, seconds: dict, reached: dict, wall: float,
           dagger_info: dict | None = None) -> dict:
    """Final full-pass numbers of every model, its parameters on disk, and ``summary.json``."""
    per_model = {}
    for m in cfg.models:
        params = states[m.model_key].params
        save_params(model_file(out, m.model_key), params)
        ev = programs[m.model_key].eval_stats
        train_loss, train_acc = loss_accuracy(ev(params, train_seqs))
        val_loss, val_acc = loss_accuracy(ev(params, val_seqs))
        per_model[m.model_key] = {
            "kind": m.kind,
            "params": param_count(params),
            "train_loss": train_loss,
            "train_accuracy": train_acc,
            "val_loss": val_loss,
            "val_accuracy": val_acc,
            "train_seconds": seconds[m.model_key],
            "seconds_to_target": reached[m.model_key],
            "file": str(model_file(out, m.model_key).relative_to(out)),
        }
    head = per_model[cfg.models[0].model_key]
    summary = {
        "name": cfg.name,
        "model": cfg.models[0].model_key,
        **{k: head[k] for k in ("params", "train_loss", "train_accuracy", "val_accuracy", "val_loss",
                                "train_seconds", "seconds_to_target")},
        "seconds": wall,
        "epochs": cfg.train.epochs,
        "target_accuracy": cfg.train.target_accuracy,
        "train_steps": int(np.sum(np.asarray(train_seqs.mask))),
        "val_steps": int(np.sum(np.asarray(val_seqs.mask))),
        "models": per_model,
        "paper": PAPER_TABLE_III,
    }
    if dagger_info is not None:
        summary["dagger"] = dagger_info
    harness.write_summary(out, summary)
    return summary


def format_table(summary: dict) -> str:
    """The Table III comparison of a summary: our numbers beside the paper's."""
    rows = [f"{'model':<16}{'params':>8}{'train loss':>12}{'train acc':>11}{'val acc':>9}{'to target':>11}"]
    for key, m in summary["models"].items():
        to = m.get("seconds_to_target")
        rows.append(f"{key:<16}{m['params']:>8}{m['train_loss']:>12.4f}{100 * m['train_accuracy']:>10.2f}%"
                    f"{100 * m['val_accuracy']:>8.2f}%{(f'{to:.1f} s' if to is not None else '-'):>11}")
        paper = PAPER_TABLE_III.get(m["kind"]) if key == m["kind"] else None
        if paper:
            rows.append(f"{'  paper':<16}{paper['params']:>8}{paper['train_loss']:>12.4f}"
                        f"{100 * paper['train_accuracy']:>10.2f}%{100 * paper['val_accuracy']:>8.2f}%{'':>11}")
    return "\n".join(rows)
