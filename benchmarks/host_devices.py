"""``--host-devices N`` for the benchmarks: it must act before jax is imported, so it is read from the raw argv.

Import this module before jax: ``from host_devices import HOST_DEVICES`` (the benchmarks run as scripts, so
their own folder is on ``sys.path``). It appends ``--xla_force_host_platform_device_count=N`` to ``XLA_FLAGS``
(one XLA device per core on a CPU); the benchmark's argparse still validates the flag and reports a bad value.
"""

from __future__ import annotations

import os
import sys


def host_devices_from_argv(argv: list[str]) -> int | None:
    """The value of ``--host-devices N`` / ``--host-devices=N`` in ``argv`` if it is a positive integer, else None."""
    for i, arg in enumerate(argv):
        value = arg.split("=", 1)[1] if arg.startswith("--host-devices=") else (
            argv[i + 1] if arg == "--host-devices" and i + 1 < len(argv) else None)
        if value is not None:
            return int(value) if value.isdigit() and int(value) >= 1 else None
    return None


HOST_DEVICES = host_devices_from_argv(sys.argv[1:])
if HOST_DEVICES is not None and "jax" not in sys.modules:
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                               + f" --xla_force_host_platform_device_count={HOST_DEVICES}").strip()
