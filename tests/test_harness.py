"""The one host loop: run-folder guard, resume, metrics, the wall-clock stop (the optimizer: test_optim.py)."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav.train as train_cmd
from jaxnav.errors import JaxnavError
from jaxnav.training import harness


def _same(a, b) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y))
               for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)))


# ---------------------------------------------------------------------------- the loop on a toy plan


def toy_plan(total: int = 5, max_seconds: float | None = None, check=None) -> harness.Plan:
    """State x f32[3]; unit k adds k + 1 (so the result shows which units ran, and in which order)."""

    def advance(state, done, wall):
        x = state["x"] * 2.0 + (done + 1)
        return {"x": x}, 1, [{"unit": done + 1, "x0": float(x[0])}], f"x0 {float(x[0])}"

    return harness.Plan(total=total, init=lambda: {"x": jnp.zeros(3)}, advance=advance, tree=lambda s: s,
                        untree=lambda s, tree, meta: tree, meta=lambda s, done: {"unit": done},
                        checkpoint_due=lambda done: done % 2 == 1 or done == total, step_key="unit",
                        keep_checkpoints=5, max_seconds=max_seconds, check=check, files={"config.yaml": "x: 1\n"})


def _lines(out: Path) -> list[dict]:
    return [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]


def test_a_stopped_run_resumes_to_the_same_state_and_metrics(tmp_path):
    whole = harness.train(toy_plan(), tmp_path / "whole", progress=False, log=lambda m: None)
    assert whole.done == 5 and [x["unit"] for x in whole.lines] == [1, 2, 3, 4, 5]
    notes = []
    stopped = harness.train(toy_plan(max_seconds=0.0), tmp_path / "run", progress=False, log=notes.append)
    assert stopped.done == 1 and "max_seconds = 0.0 reached after 1 of 5 epochs" in notes[-1]
    resumed = harness.train(toy_plan(), tmp_path / "run", resume=True, progress=False, log=notes.append)
    assert "resuming" in notes[-1] and resumed.done == 5
    assert _same(resumed.state, whole.state) and _lines(tmp_path / "run") == _lines(tmp_path / "whole")
    assert (tmp_path / "run" / "config.yaml").read_text() == "x: 1\n"


def test_resume_cuts_metrics_back_to_the_checkpoint_and_skips_a_damaged_one(tmp_path):
    out = tmp_path / "run"
    harness.train(toy_plan(total=4), out, progress=False, log=lambda m: None)  # checkpoints after 1, 3, 4
    with open(out / "metrics.jsonl", "a") as f:
        f.write(json.dumps({"unit": 9, "x0": -1.0}) + "\n")  # a line written after the last checkpoint
    for item in (out / "checkpoints" / "4").rglob("*"):
        if item.is_file():
            item.write_bytes(b"garbage")
    notes = []
    result = harness.train(toy_plan(total=4), out, resume=True, progress=False, log=notes.append)
    assert any("warning:" in n and "trying the previous checkpoint" in n for n in notes)
    assert [x["unit"] for x in result.lines] == [1, 2, 3, 4]  # resumed from 3: unit 4 run again, 9 dropped
    fresh = harness.train(toy_plan(total=4), tmp_path / "fresh", progress=False, log=lambda m: None)
    assert _same(result.state, fresh.state)


def test_a_refused_checkpoint_is_an_error_not_skipped(tmp_path):
    out = tmp_path / "run"
    harness.train(toy_plan(total=2), out, progress=False, log=lambda m: None)

    def check(meta, where):
        harness.check_compatible({"a": 1, "b": {"c": 2, "d": 3}}, {"a": 1, "b": {"c": 5, "d": 4}}, (), where)

    with pytest.raises(JaxnavError, match=r"incompatible config: b\.c is 2 there but 5 here \(and 1 more\)"):
        harness.train(toy_plan(total=2, check=check), out, resume=True, progress=False, log=lambda m: None)
    harness.check_compatible({"a": 1, "b": {"c": 2}}, {"a": 1, "b": {"c": 5}}, ("b",), "x")  # ignored: no error


def test_guard_refuses_a_folder_holding_a_run(tmp_path):
    harness.guard(tmp_path, resume=False)  # empty: fine
    (tmp_path / "summary.json").write_text("{}")
    with pytest.raises(JaxnavError, match="already holds a run; pass --resume"):
        harness.guard(tmp_path, resume=False)
    harness.guard(tmp_path, resume=True)


# ---------------------------------------------------------------------------- the command's dispatch


@pytest.mark.parametrize("argv, fragment", [
    (["--config", "robot", "--init", "scratch"], "--init: not for a robot run"),
    (["--config", "tiny", "--coordinator", "localhost:1"], "--coordinator: not for a supervised run"),
    (["--config", "ppo-tiny", "--num-processes", "2"], "needs --coordinator"),
    (["--config", "no-such-preset"], "no-such-preset: no such config file"),
])
def test_train_command_dispatches_on_the_parsed_config(argv, fragment, capsys):
    assert train_cmd.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and fragment in err and "\n" not in err


def test_resume_without_config_reads_the_run_folders_own(tmp_path, capsys):
    (tmp_path / "ppo.yaml").write_text("algo: ppo\nname: x\nppo:\n  num_envs: 30\n  num_minibatches: 4\n")
    assert train_cmd.main(["--resume", "--out", str(tmp_path)]) == 2  # read as PPO: its own validation speaks
    assert "ppo.num_envs = 30" in capsys.readouterr().err


def test_every_kind_has_a_trainer():
    from jaxnav.training import presets

    assert set(train_cmd.TRAINERS) == set(presets.KINDS)
