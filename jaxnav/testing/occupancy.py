"""The slow twin of :class:`jaxnav.agents.occupancy.OccupancyNet`: its dilated convolutions written out in NumPy
(float64), one window at a time."""

from __future__ import annotations

import numpy as np


def numpy_occupancy(params, cells: np.ndarray, dilations) -> np.ndarray:
    """f64[M, M]: the network's logits of one window ``cells`` u8[M, M] (map order) with Flax ``params`` of
    :class:`~jaxnav.agents.occupancy.OccupancyNet`: a one-hot of the cell states; per dilation ``d`` a 3 x 3
    convolution whose tap ``(a, b)`` reads the cell ``d * (a - 1, b - 1)`` away (zero outside the window), bias,
    ReLU; a 1 x 1 output."""
    layers = params["params"]
    m = cells.shape[0]
    x = np.eye(3)[np.asarray(cells, np.int64)]  # [M, M, 3]
    for i, d in enumerate(dilations):
        kernel = np.asarray(layers[f"Conv_{i}"]["kernel"], np.float64)  # [3, 3, C_in, C_out]
        y = np.zeros((m, m, kernel.shape[-1])) + np.asarray(layers[f"Conv_{i}"]["bias"], np.float64)
        padded = np.pad(x, ((d, d), (d, d), (0, 0)))
        for a in range(3):
            for b in range(3):
                y += padded[a * d: a * d + m, b * d: b * d + m, :] @ kernel[a, b]
        x = np.maximum(y, 0.0)
    last = layers[f"Conv_{len(dilations)}"]
    return (x @ np.asarray(last["kernel"], np.float64)[0, 0] + np.asarray(last["bias"], np.float64))[..., 0]


__all__ = ["numpy_occupancy"]
