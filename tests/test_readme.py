"""The README's library example runs as written (only the run folder it loads is made here, by the project's own
run-folder writer), and stays within 20 lines."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import jax
import yaml

README = Path(__file__).resolve().parents[1] / "README.md"


def library_example() -> str:
    """The Python block under the README's "As a library" heading."""
    section = README.read_text().split("## As a library", 1)[1]
    return section.split("```python", 1)[1].split("```", 1)[0]


def write_run(run):
    """A run folder of the default preset's models with fresh parameters (what training writes, untrained)."""
    from jaxnav.agents.networks import init_params
    from jaxnav.training import config as config_lib
    from jaxnav.training.runs import model_file, save_params

    cfg = config_lib.from_dict({})
    (run / "models").mkdir(parents=True)
    (run / "config.yaml").write_text(yaml.safe_dump(config_lib.to_dict(cfg)))
    (run / "summary.json").write_text("{}")
    (run / "metrics.jsonl").write_text("")
    for i, model in enumerate(cfg.models):
        save_params(model_file(run, model.model_key), init_params(model, jax.random.PRNGKey(i)))


def test_library_example_is_short():
    lines = [ln for ln in library_example().strip().splitlines() if ln.strip()]
    assert 5 <= len(lines) <= 20


def test_library_example_runs(tmp_path, monkeypatch):
    write_run(tmp_path / "runs" / "quick")
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(library_example(), "README.md", "exec"), {"__name__": "readme"})
    printed = out.getvalue().strip()
    assert printed.startswith("[") and printed.count("[") == 2  # two arrays of success flags
    assert "True" in printed.split("]")[1]  # D* Lite reaches the goals of the example
