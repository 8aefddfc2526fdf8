"""Training checkpoints through Orbax's ``CheckpointManager``: atomic, the last few kept.

A checkpoint is one step folder under ``RUN/checkpoints/`` holding two items: ``state``, the
pytree of every model's parameters and optimizer state, and ``meta``, a JSON dict (the
resolved config, the epoch reached, the elapsed seconds). Orbax writes each step into a
temporary folder and renames it when complete, so a process killed mid-write leaves the
previous checkpoint as the latest complete one; the unfinished folder is ignored and
cleaned up on the next open.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import orbax.checkpoint as ocp

from jaxnav.errors import CheckpointUnreadable


def open_manager(directory: str | Path, keep: int) -> ocp.CheckpointManager:
    """A synchronous manager over ``directory`` (created) keeping the last ``keep`` checkpoints."""
    options = ocp.CheckpointManagerOptions(
        max_to_keep=keep,
        create=True,
        enable_async_checkpointing=False,
        cleanup_tmp_directories=True,
    )
    return ocp.CheckpointManager(Path(directory).resolve(), options=options)


def save(manager: ocp.CheckpointManager, step: int, state: Any, meta: dict) -> None:
    """Write checkpoint ``step``: the ``state`` pytree and the JSON ``meta`` dict."""
    manager.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta)))
    manager.wait_until_finished()


def latest_step(manager: ocp.CheckpointManager) -> int | None:
    """The step of the last complete checkpoint, or None."""
    manager.reload()
    return manager.latest_step()


def steps_newest_first(manager: ocp.CheckpointManager) -> list[int]:
    """The steps of every complete checkpoint, newest first."""
    manager.reload()
    return sorted(manager.all_steps(), reverse=True)


def read_meta(manager: ocp.CheckpointManager, step: int) -> dict:
    """The ``meta`` dict of checkpoint ``step``; :class:`CheckpointUnreadable` if it is damaged."""
    where = Path(str(manager.directory)) / str(step)
    try:
        restored = manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))
        return dict(restored["meta"])
    except Exception as err:  # orbax and json raise many types for damaged files
        raise CheckpointUnreadable(f"{where}: checkpoint metadata unreadable: {str(err).splitlines()[0]}") from None


def restore(manager: ocp.CheckpointManager, step: int, template: Any) -> Any:
    """The ``state`` of checkpoint ``step``, with the structure, shapes and dtypes of ``template``
    (call it once the checkpoint's config is known to be compatible: a failure is then damage)."""
    abstract = jax.tree_util.tree_map(ocp.utils.to_shape_dtype_struct, template)
    where = Path(str(manager.directory)) / str(step)
    try:
        restored = manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract)))
    except Exception as err:  # orbax raises many types for a tree that does not fit
        raise CheckpointUnreadable(f"{where}: checkpoint state unreadable: {str(err).splitlines()[0]}") from None
    return restored["state"]
