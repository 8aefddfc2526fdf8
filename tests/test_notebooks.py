"""The notebooks run from top to bottom (so they cannot rot) and are committed without outputs.

``quickstart.ipynb`` generates small maps, trains the ``tiny`` preset and evaluates it;
``reproduce_paper.ipynb`` then makes its tables and curves from that run folder, on the
quick start's test maps, and ``library.ipynb`` (the README's library example, end to end) loads its agent. Parameters are injected papermill-style: a cell of assignments
right after the cell tagged ``parameters``.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"
TIMEOUT_S = 300  # per cell


def execute(name: str, params: dict, cwd: Path) -> nbformat.NotebookNode:
    """Run notebook ``name`` with ``params`` injected after its parameters cell; return it executed."""
    from nbclient import NotebookClient

    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    where = next(i for i, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", []))
    nb.cells.insert(where + 1, nbformat.v4.new_code_cell("\n".join(f"{k} = {v!r}" for k, v in params.items())))
    NotebookClient(nb, timeout=TIMEOUT_S, kernel_name="python3",
                   resources={"metadata": {"path": str(cwd)}}).execute()
    return nb


@pytest.mark.parametrize("name", ["quickstart.ipynb", "reproduce_paper.ipynb", "library.ipynb"])
def test_committed_without_outputs(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)
    assert sum("parameters" in c.metadata.get("tags", []) for c in code) == 1


@pytest.mark.slow
def test_notebooks_run_on_the_tiny_preset(tmp_path):
    work = tmp_path / "work"
    # Less work than the notebooks' defaults (each protocol and timing compiles more programs);
    # tests/test_evaluate.py covers both protocols, the timing and the protocol pieces.
    execute("quickstart.ipynb", {"WORK_DIR": str(work), "PROTOCOL": "paper", "TIME_PATHS": 0}, NOTEBOOKS)
    run = work / "run"
    assert (run / "results.md").is_file() and (run / "results.json").is_file()
    assert (run / "eval" / "curves-paper.png").is_file() and (run / "eval" / "training.png").is_file()

    nb = execute("reproduce_paper.ipynb", {
        "RUN_DIR": str(run), "MAPS": [str(work / "maps" / "test")], "PROTOCOL": "strict", "MAPS_PER_FAMILY": 2,
        "CURVE_LENGTHS": "20,40,80", "CURVE_PATHS": 100, "PIECES": False, "TIME_PATHS": 0,
    }, NOTEBOOKS)
    text = "".join(o.get("text", "") + str(o.get("data", {}).get("text/markdown", ""))
                   for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "| maze-8 | lstm |" in text and "| random-25 | astar |" in text
    assert "curves-strict.png" in text

    nb = execute("library.ipynb", {"RUN_DIR": str(run), "NUM_ENVS": 256, "NUM_STEPS": 16}, NOTEBOOKS)
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "M env steps/s" in text and "dstar-lite   success" in text and "distinct sampled walks" in text
    assert any("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs)
