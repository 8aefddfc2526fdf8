"""Several processes through ``jax.distributed`` on localhost (CPU, Gloo collectives over TCP).

The README's multi-machine instructions, tested: two processes on a free localhost port split the agents'
problems between them and gather the outcomes; the rollout of a memoryless greedy policy (per problem, cells included) and the evaluate command's report of an untrained LSTM
equal one process's; and PPO training (``python -m jaxnav.train`` with a PPO preset) in two processes, stopped
and resumed, ends with one two-device process's parameters. The two-process runs spawn real processes, so they are marked ``slow`` (each about 20-40 s
on 2 loaded cores); the slicing and the error messages are checked in-process.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest
from conftest import untrained_lstm_run

from jaxnav.errors import ConfigError
from jaxnav.sim import distributed

REPO = Path(__file__).resolve().parents[1]


def test_process_rows_cover_the_batch_in_order():
    for n, count in ((37, 2), (5, 3), (1, 2), (8, 8)):
        rows = [distributed.process_rows(n, count, i) for i in range(count)]
        np.testing.assert_array_equal(np.concatenate(rows), np.arange(n))
        assert max(map(len, rows)) - min(map(len, rows)) <= 1


def test_one_process_gathers_its_own_rows_and_bad_addresses_are_named():
    local = {"a": np.arange(4), "b": np.ones((4, 2), bool), "none": None}
    out = distributed.gather_rows(local, 4)
    np.testing.assert_array_equal(out["a"], np.arange(4))
    np.testing.assert_array_equal(out["b"], local["b"])
    assert out["none"] is None and jax.process_count() == 1
    for text in ("localhost", "localhost:", ":1234", "host:99999", "host:port"):
        with pytest.raises(ConfigError, match="--coordinator"):
            distributed.parse_address(text)
    with pytest.raises(ConfigError, match="--process-id 2"):
        distributed.initialize("localhost:1234", 2, 2)


def test_evaluate_asks_for_a_coordinator(tmp_path, capsys):
    from jaxnav import evaluate as evaluate_cmd

    assert evaluate_cmd.main(["--run", str(tmp_path), "--num-processes", "2", "--process-id", "1"]) == 2
    assert "--coordinator" in capsys.readouterr().err


# ---------------------------------------------------------------------------- two real processes


SCRIPT = textwrap.dedent("""
    import json, sys
    from pathlib import Path
    coordinator, n, i, run, maps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5]
    from jaxnav import evaluate as evaluate_cmd
    from jaxnav.sim import distributed
    if n > 1:
        distributed.initialize(coordinator, n, i)
    import jax
    import numpy as np
    from jaxnav.maps.mapio import load_pair
    from jaxnav.sim.bank import pack
    from jaxnav.sim.rules import Protocol
    from jaxnav.sim.rollout import rollout
    assert jax.process_count() == n and len(jax.local_devices()) == 1
    import jax.numpy as jnp
    from jaxnav.sim.policy import Policy
    angles = jnp.arange(8) * (jnp.pi / 4)
    greedy = Policy("greedy", lambda: (), lambda p, c, obs, k: (c, p * jnp.cos(obs[8] - angles)))  # memoryless
    bank, batch = pack([load_pair(p) for p in sorted(Path(maps).glob("*.map.scen"))])
    batch = batch.take(np.linspace(0, len(batch) - 1, 37).round().astype(int))  # 19 + 18 rows: uneven slices
    res = rollout(greedy, jnp.float32(1.0), bank, batch, Protocol.strict(), record_cells=True)
    print("ROWS", len(distributed.process_rows(len(batch))), flush=True)
    fields = ("success", "collision", "timeout", "steps", "length", "cells")
    print("ROLLOUT " + json.dumps({k: np.asarray(getattr(res, k)).tolist() for k in fields}), flush=True)
    argv = ["--run", run, "--maps", maps, "--paths-per-map", "6", "--time-paths", "0", "--no-plots", "--json",
            "--agents", "lstm", "--generous-factor", "0"]
    if n > 1:
        argv += ["--coordinator", coordinator, "--num-processes", str(n), "--process-id", str(i)]
    assert evaluate_cmd.main(argv) == 0
""")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _spawn(stem: Path, args: list[str], env: dict):
    """A Python process ``-c args...`` writing to files (pipes could fill and stall the program's other process)."""
    out, err = stem.with_suffix(".out"), stem.with_suffix(".err")
    with out.open("w") as o, err.open("w") as e:
        return subprocess.Popen([sys.executable, "-c", *args], env=env, cwd=REPO, stdout=o, stderr=e), out, err


def _wait(proc, out: Path, err: Path) -> str:
    """The process's stdout once it ended with status 0."""
    assert proc.wait(timeout=240) == 0, err.read_text()[-3000:]
    return out.read_text()


def _tiny_run(folder: Path) -> Path:
    """A run folder with one untrained paper LSTM (seeded)."""
    return untrained_lstm_run(folder, "tiny-distributed", seed=3)


def _tiny_maps(folder: Path) -> Path:
    from jaxnav.maps.generators import make_scenarios, write_pair
    from jaxnav.maps.mapio import GridMap
    from jaxnav.maps.regions import fill_unreachable

    rng = np.random.default_rng(5)
    for i in range(3):
        blocked = fill_unreachable(rng.random((18, 18)) < 0.15)
        write_pair(folder, GridMap(f"tiny-{i}", blocked), make_scenarios(blocked, f"tiny-{i}", rng, max_bucket=3))
    return folder


def _parse(stdout: str) -> tuple[dict, dict]:
    lines = stdout.strip().splitlines()
    rollout = json.loads(next(x for x in lines if x.startswith("ROLLOUT "))[len("ROLLOUT "):])
    return rollout, json.loads(next(x for x in reversed(lines) if x.startswith("{")))


def _without_times(summary: dict) -> dict:
    """The evaluate JSON without its wall-clock fields."""
    if isinstance(summary, dict):
        return {k: _without_times(v) for k, v in summary.items() if "seconds" not in k}
    return summary


@pytest.mark.slow
def test_two_processes_on_localhost_equal_one(tmp_path):
    maps = _tiny_maps(tmp_path / "maps")
    single, double = _tiny_run(tmp_path / "run-1"), _tiny_run(tmp_path / "run-2")
    env = {**os.environ, "PYTHONPATH": str(REPO), "JAX_PLATFORMS": "cpu"}
    from conftest import xla_env

    env = xla_env(env)  # one device per process
    coordinator = f"localhost:{_free_port()}"

    procs = [_spawn(tmp_path / f"p{n}-{i}", [SCRIPT, coordinator, str(n), str(i), str(run), str(maps)], env)
             for n, i, run in ((2, 0, double), (2, 1, double), (1, 0, single))]
    outs = [_wait(*p) for p in procs]
    one = outs.pop()
    rollout_1, report_1 = _parse(one)
    assert [int(o.split("ROWS ")[1].split()[0]) for o in outs + [one]] == [19, 18, 37]
    for out in outs:  # every process holds the whole gathered outcome
        rollout_2, report_2 = _parse(out)
        assert rollout_2 == rollout_1
        assert _without_times(report_2) == _without_times(report_1)
    success = np.asarray(rollout_1["success"])
    assert len(success) == 37 and 0 < success.sum() < 37  # a non-trivial outcome to compare
    assert len(set(rollout_1["steps"])) > 5
    (family,) = report_1["families"].values()
    assert family["lstm"]["paths"] == 18 and family["astar"]["success_rate"] == 1.0
    assert (double / "results.json").is_file()  # written by process 0 only


def _ppo_maps(folder: Path) -> Path:
    from jaxnav.maps.generators import make_scenarios, write_pair
    from jaxnav.maps.mapio import GridMap
    from jaxnav.maps.regions import fill_unreachable

    rng = np.random.default_rng(0)
    for i in range(8):  # enough maps for a training split
        blocked = fill_unreachable(rng.random((12, 12)) < 0.15)
        write_pair(folder, GridMap(f"tiny-{i}", blocked), make_scenarios(blocked, f"tiny-{i}", rng, max_bucket=2))
    return folder


@pytest.mark.slow
def test_ppo_training_across_two_processes_killed_and_resumed_equals_two_devices(tmp_path):
    """The whole PPO program (``python -m jaxnav.train`` with a PPO preset) in two processes of one device each,
    stopped after its first chunk and resumed from the checkpoint the two wrote together, ends with the same
    parameters and metrics as one uninterrupted process with two devices."""
    maps = _ppo_maps(tmp_path / "maps")
    common = ["-m", "jaxnav.train", "--config", str(REPO / "configs/ppo-tiny.yaml"), "--init", "scratch",
              "--maps", str(maps), "--quiet", "--no-eval", "--set", "chunk_updates=2", "--set", "ppo.num_updates=4"]
    env = {**os.environ, "PYTHONPATH": str(REPO), "JAX_PLATFORMS": "cpu"}
    from conftest import xla_env

    env = xla_env(env)
    two_devices = xla_env(env, devices=2)

    def spawn(stem, args, environ):
        out, err = stem.with_suffix(".out"), stem.with_suffix(".err")
        with out.open("w") as o, err.open("w") as e:
            return subprocess.Popen([sys.executable, *args], env=environ, cwd=REPO, stdout=o, stderr=e), out, err

    def pair(tag, extra):
        coordinator = f"localhost:{_free_port()}"
        return [spawn(tmp_path / f"{tag}{i}", [*common, *extra, "--out", str(tmp_path / "two"), "--coordinator",
                                               coordinator, "--num-processes", "2", "--process-id", str(i)], env)
                for i in (0, 1)]

    first = pair("first", ["--set", "max_seconds=0"])  # stops after the first chunk of 2 updates
    one = spawn(tmp_path / "one", [*common, "--set", "ppo.num_devices=2", "--out", str(tmp_path / "one")], two_devices)
    outs = [_wait(*p) for p in first]
    assert "(2 updates," in outs[0] and "run folder" not in outs[1]  # process 0 alone reports
    assert not (tmp_path / "two/checkpoints/4").exists() and (tmp_path / "two/checkpoints/2").is_dir()
    resumed = [_wait(*p) for p in pair("resumed", ["--resume"])]
    assert "(4 updates," in resumed[0]
    assert "(4 updates," in _wait(*one)
    assert "resuming" in (tmp_path / "resumed0.err").read_text()

    from jaxnav.training.runs import load_run

    a, b = (load_run(tmp_path / name).agents["lstm"].params for name in ("one", "two"))
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=2e-4, atol=2e-5)
    lines = [[json.loads(x) for x in (tmp_path / name / "metrics.jsonl").read_text().splitlines()]
             for name in ("one", "two")]
    assert [x["update"] for x in lines[1]] == [1, 2, 3, 4]
    for x, y in zip(*lines, strict=True):
        for key in ("episodes", "success_rate", "loss", "approx_kl"):
            np.testing.assert_allclose(x[key], y[key], rtol=2e-4, atol=1e-7)
