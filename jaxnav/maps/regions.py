"""Free regions of a map: where an agent can go (4-connected free cells, which is the move rule's
connectivity: a legal diagonal needs both side cells free). Shared by every generator."""

from __future__ import annotations

import numpy as np


def largest_region(blocked: np.ndarray) -> np.ndarray:
    """bool[H, W]: the largest 4-connected region of free cells (where agents can go)."""
    from scipy import ndimage

    labels, count = ndimage.label(~blocked)
    if count == 0:
        return np.zeros_like(blocked)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return labels == int(np.argmax(sizes))


def fill_unreachable(blocked: np.ndarray) -> np.ndarray:
    """bool[H, W]: ``blocked`` with every free cell outside the largest free region blocked too."""
    return ~largest_region(blocked)
