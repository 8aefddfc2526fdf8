"""The one host loop of every trainer (supervised, DAgger, PPO, robot): run folder, resume, metrics, bar.

An algorithm hands the harness a :class:`Plan`: how many units it runs (epochs over all models, PPO
updates), how to make a fresh state, how to advance it (its own jitted pieces, PureJaxRL's ``make_train``
shape), what to checkpoint and log. :func:`train` owns the rest: the Orbax checkpoints (resume from the
newest readable one, damaged ones skipped with a note, an incompatible one an error naming the key),
``metrics.jsonl`` (rewritten atomically after every advance, cut back to the checkpoint on resume), the
progress bar (:func:`jaxnav.progress.progress_bar`) and the wall-clock stop (``max_seconds``). With several
processes (``jax.distributed``) every process runs the loop and writes its checkpoint shards, process 0
alone (``writer``) the other files. :func:`guard` is the run folder's rule, :func:`write_summary` the last file
(the one optimizer builder: :mod:`jaxnav.training.optim`). The folder's format: ``docs/run-folder.md``.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from jaxnav.errors import CheckpointUnreadable, JaxnavError
from jaxnav.fileio import atomic_write_text
from jaxnav.fileio import read_jsonl as read_metrics
from jaxnav.progress import progress_bar
from jaxnav.training import checkpoint as ckpt
from jaxnav.training import presets

# ---------------------------------------------------------------------------- the run folder


def default_out(name: str) -> Path:
    """``runs/<name>-<timestamp>``."""
    return Path("runs") / f"{name}-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}"


def guard(out: Path, resume: bool) -> None:
    """Refuse to start a fresh run in a folder that holds one (checkpoints or a summary) without ``resume``."""
    out = Path(out)
    if not resume and ((out / "checkpoints").exists() or (out / "summary.json").exists()):
        raise JaxnavError(f"{out}: already holds a run; pass --resume to continue it or choose another --out")


def check_compatible(saved: Any, current: Any, ignore: tuple[str, ...], where: str) -> None:
    """Raise JaxnavError naming the first differing key (and how many more) when ``saved`` (the config a
    checkpoint was made with: dataclass or dict) cannot be resumed by ``current``; ``ignore``: keys that may differ."""
    diffs = presets.differences(saved, current, ignore=ignore)
    if diffs:
        key, there, here = diffs[0]
        more = f" (and {len(diffs) - 1} more)" if len(diffs) > 1 else ""
        raise JaxnavError(f"{where}: checkpoint is from an incompatible config: {key} is {there!r} there "
                          f"but {here!r} here{more}")


def write_metrics(path: Path, lines: list[dict]) -> None:
    """``metrics.jsonl``: one JSON object a line, written atomically."""
    atomic_write_text(path, "".join(json.dumps(line) + "\n" for line in lines))


def write_summary(out: Path, summary: dict) -> None:
    """``summary.json``, atomically."""
    atomic_write_text(Path(out) / "summary.json", json.dumps(summary, indent=1))


# ---------------------------------------------------------------------------- the loop


@dataclasses.dataclass
class Plan:
    """What an algorithm gives the harness: its state and pure pieces; the harness runs the host loop.

    ``advance(state, done, wall) -> (state, units, metric lines, bar text)`` runs the next units from ``done``
    (``wall()``: the run's wall seconds so far, across resumes); ``tree(state)`` is the pytree checkpointed
    and ``untree(state, tree, meta)`` puts a restored one back; ``meta(state, done)`` the JSON beside it (the
    harness adds ``wall_seconds``). ``check(meta, where)`` raises on a checkpoint this run cannot continue
    (:class:`CheckpointUnreadable` for a damaged one, skipped).
    """

    total: int  # units in the whole run
    init: Callable[[], Any]  # () -> fresh state
    advance: Callable[[Any, int, Callable[[], float]], tuple[Any, int, list[dict], str]]
    tree: Callable[[Any], Any]
    untree: Callable[[Any, Any, dict], Any]
    meta: Callable[[Any, int], dict]  # (state, units done) -> JSON dict
    checkpoint_due: Callable[[int], bool]  # after `done` units: save a checkpoint?
    step_key: str  # the metrics field holding the units done (lines past the checkpoint are cut on resume)
    desc: str = "training"
    unit: str = "epoch"
    keep_checkpoints: int = 3  # 0: never checkpoint
    max_seconds: float | None = None  # stop after the first advance past this wall time
    check: Callable[[dict, str], None] | None = None
    agree: Callable[[bool], bool] = bool  # several processes: one decision for all (process 0's)
    files: dict[str, str] = dataclasses.field(default_factory=dict)  # name -> text, written once resuming is settled


@dataclasses.dataclass
class Result:
    """What :func:`train` ends with."""

    state: Any
    done: int  # units done (== plan.total unless max_seconds stopped it)
    lines: list[dict]  # every metric line of the run
    wall: Callable[[], float]  # the run's wall seconds, across resumes


def last_readable(manager, ck_dir: Path, plan: Plan, template, log: Callable[[str], None]):
    """``(step, meta, state)`` of the newest checkpoint that reads back, skipping damaged ones with a one-line
    note; ``(None, None, None)`` when there is none. A checkpoint ``plan.check`` refuses is an error, never skipped."""
    steps = ckpt.steps_newest_first(manager)
    for step in steps:
        where = str(ck_dir / str(step))
        try:
            meta = ckpt.read_meta(manager, step)
            if plan.check is not None:
                plan.check(meta, where)
            tree = ckpt.restore(manager, step, plan.tree(template))
            return step, meta, plan.untree(template, tree, meta)
        except CheckpointUnreadable as err:
            log(f"warning: {err}; trying the previous checkpoint")
    if steps:
        raise JaxnavError(f"{ck_dir}: no checkpoint could be read back ({len(steps)} damaged)")
    return None, None, None


def train(plan: Plan, out: str | Path, resume: bool = False, progress: bool = True,
          log: Callable[[str], None] = print, writer: bool = True) -> Result:
    """Run ``plan`` into run folder ``out`` (created), resuming from its last checkpoint with ``resume``."""
    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    state = plan.init()
    done, lines, wall_before = 0, [], 0.0
    manager = ckpt.open_manager(out / "checkpoints", plan.keep_checkpoints) if plan.keep_checkpoints else None
    try:
        if resume and manager is not None:
            last, meta, restored = last_readable(manager, out / "checkpoints", plan, state, log)
            if last is not None:
                state, done = restored, int(last)
                wall_before = float(meta["wall_seconds"]) - (time.perf_counter() - t_start)
                lines = [x for x in read_metrics(out / "metrics.jsonl") if x[plan.step_key] <= done]
                log(f"resuming {out} from checkpoint {last} ({plan.unit} {done} of {plan.total})")
        if writer:
            for name, text in plan.files.items():
                atomic_write_text(out / name, text)
            write_metrics(out / "metrics.jsonl", lines)

        def wall() -> float:
            return wall_before + time.perf_counter() - t_start

        bar = progress_bar(desc=plan.desc, total=plan.total, initial=done, unit=plan.unit,
                           enabled=progress and writer, dynamic_ncols=True)
        try:
            while done < plan.total:
                state, n, new, text = plan.advance(state, done, wall)
                done += n
                lines += new
                if writer:
                    write_metrics(out / "metrics.jsonl", lines)
                if manager is not None and plan.checkpoint_due(done):
                    ckpt.save(manager, done, plan.tree(state), {**plan.meta(state, done), "wall_seconds": wall()})
                bar.set_postfix_str(text)
                bar.update(n)
                over = plan.max_seconds is not None and wall() >= plan.max_seconds
                if plan.agree(over):
                    log(f"max_seconds = {plan.max_seconds} reached after {done} of {plan.total} {plan.unit}s")
                    break
        finally:
            bar.close()
    finally:
        if manager is not None:
            manager.close()
    return Result(state, done, lines, wall)
