"""Shared fixtures: the Moving AI benchmark folder and tiny hand-made maps."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def movingai_root() -> Path:
    """``$JAXNAV_MOVINGAI``, or ``../shared/movingai`` beside the repository root."""
    return Path(os.environ.get("JAXNAV_MOVINGAI", REPO.parent / "shared" / "movingai")).resolve()


@pytest.fixture(scope="session")
def movingai() -> Path:
    """The benchmark folder. In CI (``CI`` set) a missing folder is a failure, never a skip."""
    root = movingai_root()
    if not (root / "dao").is_dir():
        if os.environ.get("CI"):
            pytest.fail(f"Moving AI benchmark folder not found at {root} (set JAXNAV_MOVINGAI)")
        pytest.skip(f"Moving AI benchmark folder not found at {root} (set JAXNAV_MOVINGAI)")
    return root


@pytest.fixture
def tiny_maze() -> np.ndarray:
    """A 5x5 map (bool[5, 5], True = blocked) with one wall and a gap."""
    rows = [
        ".....",
        ".@@@.",
        ".@...",
        ".@.@.",
        "...@.",
    ]
    return np.array([[ch == "@" for ch in row] for row in rows])
