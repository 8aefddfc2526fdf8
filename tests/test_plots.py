"""Pictures: every plot writes a valid, non-blank PNG; the CSV and metrics readers."""

from __future__ import annotations

import json

import matplotlib.image as mpimg
import numpy as np
import pytest

from jaxnav.errors import JaxnavError
from jaxnav.reporting import plots
from jaxnav.reporting.stats import wilson_interval
from jaxnav.training import runs

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def assert_png(path, min_size=(100, 100)):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    image = mpimg.imread(path)
    assert image.shape[0] >= min_size[0] and image.shape[1] >= min_size[1]
    assert image[..., :3].std() > 0.01  # something was drawn
    return image


def test_examples_png(tmp_path, tiny_maze):
    astar = np.array([[0, 0], [0, 1], [0, 2], [0, 3], [0, 4], [1, 4], [2, 4]])
    agent = np.array([[0, 0], [1, 0], [2, 0], [3, 0]])
    examples = [
        plots.PathExample("solved", tiny_maze, (0, 0), (2, 4), astar, astar, "success"),
        plots.PathExample("failed", tiny_maze, (0, 0), (2, 4), astar, agent, "timeout", agent="mlp"),
        plots.PathExample("no path", tiny_maze, (0, 0), (2, 4), astar, np.zeros((0, 2), int), "collision"),
    ]
    path = plots.plot_examples(tmp_path / "ex.png", examples, "tiny", columns=2)
    assert path == tmp_path / "ex.png"
    assert_png(path)
    with pytest.raises(JaxnavError):
        plots.plot_examples(tmp_path / "none.png", [])


def test_crop_keeps_both_paths_inside():
    blocked = np.zeros((200, 300), bool)
    ex = plots.PathExample("t", blocked, (100, 50), (120, 250), np.array([[100, 50], [120, 250]]),
                           np.array([[100, 50], [90, 40]]), "timeout")
    r0, r1, c0, c1 = plots._crop(ex)
    assert r0 <= 90 and r1 > 120 and c0 <= 40 and c1 > 250
    assert 0 <= r0 < r1 <= 200 and 0 <= c0 < c1 <= 300


def _points():
    pts = []
    for family in ("maze-8", "random-25"):
        for agent, base in (("lstm", 0.9), ("mlp", 0.6)):
            for limit in (25, 50, 100):
                n = 1000
                k = int(n * base * 25 / limit)
                low, high = wilson_interval(k, n)
                pts.append(plots.CurvePoint(family, agent, float(limit), n, k, low, high))
    return pts


def test_success_curves_png_and_csv(tmp_path):
    pts = _points()
    assert_png(plots.plot_success_curves(tmp_path / "c.png", pts, "title", "protocol `strict`: ..."))
    csv = plots.curves_csv(pts, "strict").splitlines()
    assert csv[0] == ",".join(plots.CURVE_COLUMNS)
    assert len(csv) == 1 + len(pts)
    first = csv[1].split(",")
    assert first[:5] == ["strict", "maze-8", "lstm", "25", "1000"]
    assert float(first[6]) == pytest.approx(0.9)
    with pytest.raises(JaxnavError):
        plots.plot_success_curves(tmp_path / "none.png", [], "t")


def test_training_curves_png(tmp_path):
    lines = [{"epoch": e, "models": {m: {"train_loss": 1 / e, "train_accuracy": 1 - 1 / (e + 1), "val_loss": 1.2 / e,
                                         "val_accuracy": 0.9 - 1 / (e + 2), "seconds": e}
                                     for m in ("lstm", "mlp")}, "wall_seconds": e} for e in range(1, 6)]
    path = tmp_path / "metrics.jsonl"
    path.write_text("".join(json.dumps(x) + "\n" for x in lines) + "\n")
    records = runs.read_metrics(path)
    assert len(records) == 5
    assert_png(plots.plot_training_curves(tmp_path / "t.png", records))
    flat = [{"step": s, "model": "lstm", "loss": 1.0 / s} for s in range(1, 4)]
    assert_png(plots.plot_training_curves(tmp_path / "flat.png", flat))
    with pytest.raises(JaxnavError):
        plots.plot_training_curves(tmp_path / "none.png", [{"epoch": 1, "note": "x"}])
    (tmp_path / "bad.jsonl").write_text('{"epoch": 1}\nnot json\n')
    with pytest.raises(JaxnavError, match="bad.jsonl:2"):
        runs.read_metrics(tmp_path / "bad.jsonl")


def test_import_and_plot_keep_the_backend(tmp_path):
    """Importing and using the plots module never switches matplotlib's (a notebook's) backend."""
    import subprocess
    import sys

    code = ("import matplotlib; matplotlib.use('pdf'); from jaxnav.reporting import plots; import numpy as np; "
            f"plots.plot_examples({str(tmp_path / 'x.png')!r}, [plots.PathExample('t', np.zeros((4, 4), bool), (0, 0), "
            "(3, 3), np.array([[0, 0], [3, 3]]), np.array([[0, 0], [3, 3]]), 'success', 'lstm')]); "
            "assert matplotlib.get_backend() == 'pdf', matplotlib.get_backend()")
    subprocess.run([sys.executable, "-c", code], check=True)
