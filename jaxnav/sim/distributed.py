"""Several processes (machines) as one program: ``jax.distributed`` start-up, each process's rows, the gather.

:func:`initialize` starts ``jax.distributed`` (on a CPU with the Gloo collectives, over TCP, so it works
between processes on one host or on several); every process must call it, with the same coordinator
address and process count, before any other JAX call. Then a batch of ``N`` rows is split into
contiguous slices (:func:`process_rows`: ``np.array_split`` order, process 0 first), each process works
on its own slice with its local devices, and :func:`gather_rows` puts the per-row results back
together on every process (``multihost_utils.process_allgather`` of slices padded to one length).
:func:`jaxnav.sim.rollout.rollout` does this by itself when ``jax.process_count() > 1``.
"""

from __future__ import annotations

import jax
import numpy as np

from jaxnav.errors import ConfigError

_STARTED: tuple[str, int, int] | None = None  # the (coordinator, processes, id) this process started with


def parse_address(text: str) -> tuple[str, int]:
    """``"HOST:PORT"`` -> ``(host, port)``; ConfigError naming the text."""
    host, sep, port = str(text).rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"--coordinator {text!r}: expected HOST:PORT, e.g. localhost:12355")
    return host, int(port)


def initialize(coordinator: str, num_processes: int, process_id: int) -> None:
    """Join the ``num_processes``-process program at ``coordinator`` (HOST:PORT; process 0 listens there)
    as process ``process_id``; a second call with the same arguments does nothing."""
    global _STARTED
    parse_address(coordinator)
    if num_processes < 1 or not 0 <= process_id < num_processes:
        raise ConfigError(f"--process-id {process_id} with --num-processes {num_processes}: expected "
                          f"0 <= process id < number of processes")
    wanted = (str(coordinator), int(num_processes), int(process_id))
    if _STARTED is not None:
        if _STARTED != wanted:
            raise ConfigError(f"jax.distributed already started as {_STARTED}, not {wanted}")
        return
    if num_processes == 1:
        _STARTED = wanted
        return
    jax.config.update("jax_cpu_collectives_implementation", "gloo")  # CPU collectives across processes
    jax.distributed.initialize(coordinator, num_processes=num_processes, process_id=process_id)
    _STARTED = wanted


def process_rows(n: int, count: int | None = None, index: int | None = None) -> np.ndarray:
    """i64[n_i]: the rows of a batch of ``n`` this process works on (default: ``jax.process_index()`` of
    ``jax.process_count()``), a contiguous slice in ``np.array_split`` order."""
    count = jax.process_count() if count is None else count
    index = jax.process_index() if index is None else index
    return np.array_split(np.arange(n), count)[index]


def gather_rows(local, n: int):
    """The pytree ``local`` (leaves [n_i, ...], this process's :func:`process_rows` of ``n``) gathered on every
    process: leaves [n, ...] in row order (with one process: ``local`` as NumPy)."""
    from jax.experimental import multihost_utils

    count = jax.process_count()
    if count == 1:
        return jax.tree_util.tree_map(np.asarray, local)
    sizes = [len(r) for r in np.array_split(np.arange(n), count)]
    width = max(sizes)

    def pad(x):
        x = np.asarray(x)
        return np.concatenate([x, np.zeros((width - x.shape[0],) + x.shape[1:], x.dtype)]) if x.shape[0] < width else x

    stacked = multihost_utils.process_allgather(jax.tree_util.tree_map(pad, local), tiled=False)  # [P, width, ...]
    return jax.tree_util.tree_map(
        lambda x: np.concatenate([np.asarray(x)[i, :size] for i, size in enumerate(sizes)]), stacked)


def host_value(tree):
    """The pytree ``tree`` as NumPy on this process: a leaf that spans other processes' devices must be
    replicated (``sharding.is_fully_replicated``), and its local copy is taken; ValueError otherwise."""
    def one(x):
        if not isinstance(x, jax.Array) or x.is_fully_addressable:
            return np.asarray(x)
        if not x.sharding.is_fully_replicated:
            raise ValueError(f"host_value: an array of shape {x.shape} is split across processes; gather it first")
        return np.asarray(x.addressable_data(0))

    return jax.tree_util.tree_map(one, tree)


def agree(value: bool) -> bool:
    """Process 0's ``value`` on every process (one process: ``value``): for host-loop decisions, such as
    stopping on a wall-clock limit, that every process must take together."""
    if jax.process_count() == 1:
        return bool(value)
    from jax.experimental import multihost_utils

    return bool(multihost_utils.broadcast_one_to_all(np.asarray(bool(value))))


def barrier(name: str) -> None:
    """Wait until every process reaches ``barrier(name)`` (one process: return)."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)


__all__ = ["agree", "barrier", "gather_rows", "host_value", "initialize", "parse_address", "process_rows"]
