"""The one progress bar of every command: tqdm on stderr, so stdout stays the command's output."""

from __future__ import annotations

import sys
from collections.abc import Iterable


def progress_bar(items: Iterable | None = None, *, desc: str | None = None, total: int | None = None,
                 unit: str = "it", enabled: bool | None = True, **options):
    """A tqdm bar over ``items`` (or counting to ``total``) on stderr.

    ``enabled``: True shows it, False hides it, None shows it only when stderr is a terminal. A hidden bar
    still iterates ``items`` and accepts ``update``/``close``. ``options`` go to tqdm (``leave``, ``initial``...).
    """
    from tqdm import tqdm

    return tqdm(items, desc=desc, total=total, unit=unit, file=sys.stderr,
                disable=None if enabled is None else not enabled, **options)
