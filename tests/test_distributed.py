"""Several processes through ``jax.distributed`` on localhost (CPU, Gloo collectives over TCP).

The README's multi-machine instructions, tested: two processes on a free localhost port split the agents'
problems between them and gather the outcomes; the rollout of a memoryless greedy policy (per problem, cells included) and the evaluate command's report of an untrained LSTM
equal one process's; and the PPO update of their environments (one gradient mean over both,
:func:`jaxnav.training.ppo.make_process_update`) equals one process's with two devices on the same batch. The two-process runs spawn real processes, so they are marked ``slow`` (each about 20-40 s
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
    from jaxnav.sim.env import Protocol
    from jaxnav.sim.rollout import rollout
    assert jax.process_count() == n and len(jax.local_devices()) == 1
    import jax.numpy as jnp
    from jaxnav.sim.policy import Policy
    angles = jnp.arange(8) * (jnp.pi / 4)
    greedy = Policy("greedy", lambda: (), lambda p, c, obs: (c, p * jnp.cos(obs[8] - angles)))  # memoryless
    bank, batch = pack([load_pair(p) for p in sorted(Path(maps).glob("*.map.scen"))])
    batch = batch.take(np.linspace(0, len(batch) - 1, 37).round().astype(int))  # 19 + 18 rows: uneven slices
    res = rollout(greedy, jnp.float32(1.0), bank, batch, Protocol.strict(), record_cells=True)
    print("ROWS", len(distributed.process_rows(len(batch))), flush=True)
    print("ROLLOUT " + json.dumps({k: np.asarray(v).tolist() for k, v in res._asdict().items()}), flush=True)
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
    from jaxnav.agents.models import ModelConfig, init_params
    from jaxnav.training import config as config_lib
    from jaxnav.training.runs import model_file, save_params

    folder.mkdir()
    cfg = config_lib.Config(name="tiny-distributed", models=(ModelConfig(kind="lstm"),))
    (folder / "config.yaml").write_text(config_lib.to_yaml(cfg))
    (folder / "summary.json").write_text(json.dumps({"models": {}}))
    save_params(model_file(folder, "lstm"), init_params(cfg.models[0], jax.random.key(3)))
    return folder


def _tiny_maps(folder: Path) -> Path:
    from jaxnav.maps.generate import make_scenarios, write_pair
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
    env.pop("XLA_FLAGS", None)  # one device per process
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


PPO_SCRIPT = textwrap.dedent("""
    import json, sys
    coordinator, i = sys.argv[1], int(sys.argv[2])  # i = -1: one process with two host devices
    from jaxnav.sim import distributed
    if i >= 0:
        distributed.initialize(coordinator, 2, i)
    import jax, numpy as np
    from jaxnav.agents.models import ModelConfig, init_params
    from jaxnav.training import ppo
    model, t, n = ModelConfig(), 12, 32
    s = ppo.PPOSettings(num_envs=n, num_steps=t, update_epochs=2, num_minibatches=1, learning_rate=3e-3, bc_coef=0.5)
    rng = np.random.default_rng(0)  # the same synthetic batch in every process
    legal = rng.random((t, n, 8)) < 0.6
    legal[..., 0] = True
    action = np.argmax(legal * rng.random((t, n, 8)), axis=-1).astype(np.int32)
    traj = ppo.Transition(obs=rng.uniform(0, 9, (t, n, 11)).astype(np.float32), legal=legal,
                          reset=rng.random((t, n)) < 0.1, action=action,
                          logp=np.log(rng.uniform(0.1, 0.9, (t, n))).astype(np.float32),
                          value=rng.normal(size=(t, n)).astype(np.float32),
                          reward=rng.normal(size=(t, n)).astype(np.float32), done=rng.random((t, n)) < 0.1,
                          expert=legal & (rng.random((t, n, 8)) < 0.5))
    adv, targets = (rng.normal(size=(t, n)).astype(np.float32) for _ in range(2))
    key = jax.random.PRNGKey(1)
    params = {"actor": init_params(model, key), "critic": ppo.init_critic(key, ppo.critic_inputs(model), 16)}
    carry0 = jax.tree_util.tree_map(lambda c: np.asarray(c), ppo.batch_carry(model, n))
    if i < 0:
        update, optimizer = ppo.make_sharded_update(model, s, 2)
        mine = np.arange(n)
    else:
        update, optimizer = ppo.make_process_update(model, s)
        mine = distributed.process_rows(n)
    env0 = lambda x: np.asarray(x)[mine]
    env1 = lambda x: np.asarray(x)[:, mine]
    got = update(params, optimizer.init(params), jax.tree_util.tree_map(env0, carry0),
                 jax.tree_util.tree_map(env1, traj), env1(adv), env1(targets), key)
    moved = max(float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) for a, b in
                zip(jax.tree_util.tree_leaves(got[0]), jax.tree_util.tree_leaves(params)))
    flat = [np.asarray(x, np.float64).ravel().tolist() for x in jax.tree_util.tree_leaves(got)]
    print("PPO", len(mine), moved, json.dumps(flat), flush=True)
""")


@pytest.mark.slow
def test_ppo_update_across_two_processes_equals_two_devices(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO), "JAX_PLATFORMS": "cpu"}
    env.pop("XLA_FLAGS", None)
    coordinator = f"localhost:{_free_port()}"
    two_devices = {**env, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    procs = [_spawn(tmp_path / f"p{i}", [PPO_SCRIPT, coordinator, str(i)], two_devices if i < 0 else env)
             for i in (0, 1, -1)]
    results = []
    for proc in procs:
        out = _wait(*proc)
        _, rows, moved, flat = next(x for x in out.splitlines() if x.startswith("PPO ")).split(" ", 3)
        results.append((int(rows), float(moved), json.loads(flat)))
    assert [r[0] for r in results] == [16, 16, 32] and results[2][1] > 1e-4  # half the environments each; it moved
    for _, _, flat in results[:2]:  # parameters, optimizer state and losses
        for a, b in zip(flat, results[2][2], strict=True):
            np.testing.assert_allclose(a, b, rtol=2e-4, atol=2e-5)
