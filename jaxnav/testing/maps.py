"""Slow twins of the map code: the 4-connected component count by plain BFS."""

from __future__ import annotations

from collections import deque

import numpy as np


def bfs_component_count(free: np.ndarray) -> int:
    """4-connected components of ``free`` by plain BFS (the twin of the generators' region labelling)."""
    seen = np.zeros_like(free)
    count = 0
    for r0, c0 in zip(*np.nonzero(free)):
        if seen[r0, c0]:
            continue
        count += 1
        seen[r0, c0] = True
        queue = deque([(r0, c0)])
        while queue:
            r, c = queue.popleft()
            for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                nr, nc = r + dr, c + dc
                if 0 <= nr < free.shape[0] and 0 <= nc < free.shape[1] and free[nr, nc] and not seen[nr, nc]:
                    seen[nr, nc] = True
                    queue.append((nr, nc))
    return count
