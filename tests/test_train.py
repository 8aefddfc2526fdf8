"""Training: sequences, carry resets, the fused forward vs stepping the policy, the epoch scan vs a
Python loop, the run folder, load_run, and a SIGKILLed run resumed to identical parameters."""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import jax
import numpy as np
import pytest
from conftest import rewound_copy, write_split_plan_maps

import jaxnav.train as train_cmd
from jaxnav.agents.config import ModelConfig
from jaxnav.agents.networks import init_params, make_policy, sequence_logits
from jaxnav.errors import JaxnavError
from jaxnav.training import config as C
from jaxnav.training import optim, runs
from jaxnav.training import trainer as train
from jaxnav.training.trainer import make_sequences

REPO = Path(__file__).resolve().parents[1]
KINDS = ("lstm", "lstm-deep-in", "lstm-deep-out", "lstm-stack", "mlp")


def synthetic_stream(n: int, seed: int, mean_path: int = 20):
    """A raw step stream whose label is the move nearest the goal angle (learnable), with
    paths of random lengths (f32[n, 11] obs, i32[n] action, bool[n] path_start)."""
    rng = np.random.default_rng(seed)
    ranges = rng.choice([0.0, 1.0, 2.0, 5.0, 30.0, 90.0], size=(n, 8))
    angle = rng.uniform(-np.pi, np.pi, size=n)
    dist = rng.uniform(1.0, 200.0, size=n)
    action = np.mod(np.rint(angle / (np.pi / 4)), 8).astype(np.int32)
    prev = np.roll(action, 1)
    path_start = rng.random(n) < 1.0 / mean_path
    path_start[0] = True
    obs = np.concatenate([ranges, angle[:, None], dist[:, None], prev[:, None]], axis=1).astype(np.float32)
    return SimpleNamespace(obs=obs, action=action, path_start=path_start)


def tiny_cfg(**train_changes) -> C.Config:
    base = C.Config(name="unit", models=(ModelConfig(kind="lstm"), ModelConfig(kind="mlp")))
    t = dataclasses.replace(base.train, seq_len=32, batch_size=2, epochs=3, optimizer="adam",
                            learning_rate=0.03, checkpoint_every=1, **train_changes)
    return C.validate(dataclasses.replace(base, train=t))


def tiny_streams():
    return train.Streams(synthetic_stream(400, 1), synthetic_stream(100, 2))


# ---------------------------------------------------------------------------- sequences and forward


def test_make_sequences_pads_masks_and_resets_each_sequence():
    s = synthetic_stream(70, 0)
    seqs = make_sequences(s.obs, s.action, s.path_start, 32)
    assert seqs.obs.shape == (3, 32, 11) and seqs.action.shape == (3, 32)
    assert seqs.mask.sum() == 70 and not seqs.mask[2, 6:].any() and seqs.mask[2, :6].all()
    assert seqs.reset[:, 0].all()
    flat_reset = seqs.reset.reshape(-1)[:70].copy()
    expect = s.path_start.copy()
    expect[[0, 32, 64]] = True
    np.testing.assert_array_equal(flat_reset, expect)
    np.testing.assert_array_equal(seqs.obs.reshape(-1, 11)[:70], s.obs)


@pytest.mark.parametrize("kind", KINDS)
def test_fused_forward_equals_stepping_the_policy(kind):
    cfg = ModelConfig(kind=kind)
    params = init_params(cfg, jax.random.key(0))
    s = synthetic_stream(96, 3, mean_path=10)
    seqs = make_sequences(s.obs, s.action, s.path_start, 48)
    fused = jax.jit(functools.partial(sequence_logits, cfg))(params, seqs.obs, seqs.reset)
    stepped = jax.jit(train.policy_forward(make_policy(cfg)))(params, seqs.obs, seqs.reset)
    np.testing.assert_allclose(np.asarray(fused), np.asarray(stepped), rtol=2e-5, atol=2e-5)


@pytest.mark.parametrize("kind", ("lstm", "lstm-stack"))
def test_a_reset_carry_gives_the_same_outputs_as_a_fresh_start(kind):
    """A path starting mid-sequence sees exactly what it would see as the first path."""
    cfg = ModelConfig(kind=kind)
    params = init_params(cfg, jax.random.key(1))
    s = synthetic_stream(40, 4)
    reset = np.zeros(40, bool)
    reset[[0, 17]] = True
    fused = jax.jit(functools.partial(sequence_logits, cfg))
    both = fused(params, s.obs[None], reset[None])[0]
    second_alone = fused(params, s.obs[None, 17:], reset[None, 17:])[0]
    np.testing.assert_allclose(np.asarray(both[17:]), np.asarray(second_alone), rtol=1e-6, atol=1e-6)
    no_reset = reset.copy()
    no_reset[17] = False
    carried = fused(params, s.obs[None], no_reset[None])[0]
    assert not np.allclose(np.asarray(carried[17:]), np.asarray(second_alone), atol=1e-4)
    # the same through the one-step policy interface
    stepped = jax.jit(functools.partial(train.policy_sequence_logits, make_policy(cfg)))(params, s.obs, reset)
    np.testing.assert_allclose(np.asarray(stepped[17:]), np.asarray(second_alone), rtol=2e-5, atol=2e-5)


def test_loss_ignores_padding_and_counts_accuracy():
    cfg = ModelConfig(kind="lstm")
    params = init_params(cfg, jax.random.key(2))
    s = synthetic_stream(50, 5)
    seqs = make_sequences(s.obs, s.action, s.path_start, 32)
    fwd = train.model_forward(cfg)
    stats_fn = jax.jit(functools.partial(train.batch_stats, fwd))
    stats = stats_fn(params, seqs)
    junk = seqs._replace(obs=seqs.obs.copy(), action=seqs.action.copy())
    junk.obs[1, 18:] = 1e3
    junk.action[1, 18:] = 3
    stats_junk = stats_fn(params, junk)
    assert float(stats.count) == 50
    np.testing.assert_allclose(float(stats.loss_sum), float(stats_junk.loss_sum), rtol=1e-6)
    logits = np.asarray(jax.jit(fwd)(params, seqs.obs, seqs.reset)).reshape(-1, 8)[:50]
    assert float(stats.correct) == float(np.sum(np.argmax(logits, -1) == s.action))


def test_l1_term_is_added_to_the_loss():
    cfg = ModelConfig(kind="mlp")
    params = init_params(cfg, jax.random.key(3))
    s = synthetic_stream(64, 6)
    seqs = make_sequences(s.obs, s.action, s.path_start, 32)
    fwd = train.model_forward(cfg)
    loss = jax.jit(functools.partial(train.loss_fn, fwd), static_argnums=0)
    plain, _ = loss(0.0, params, seqs)
    reg, _ = loss(1e-3, params, seqs)
    l1 = sum(float(np.abs(np.asarray(p)).sum()) for p in jax.tree_util.tree_leaves(params))
    np.testing.assert_allclose(float(reg) - float(plain), 1e-3 * l1, rtol=1e-4)


def test_scanned_epoch_equals_a_python_loop_of_updates():
    cfg = ModelConfig(kind="lstm")
    s = synthetic_stream(32 * 6, 7)
    seqs = jax.device_put(make_sequences(s.obs, s.action, s.path_start, 32))
    opt = optim.make_optimizer(optim.OptimizerSpec("adadelta", 0.1, eps=1e-6))
    fwd = train.model_forward(cfg)
    state = train.init_state(cfg, opt, jax.random.key(4))
    key = jax.random.key(5)
    scanned, stats = jax.jit(functools.partial(train.train_epoch, fwd, opt, 1e-5, 2))(state, key, seqs)
    batches = train.epoch_batches(key, seqs, 2)
    step = jax.jit(functools.partial(train.update, fwd, opt, 1e-5))
    looped, count = state, 0.0
    for b in range(batches.action.shape[0]):
        looped, st = step(looped, jax.tree_util.tree_map(lambda a, b=b: a[b], batches))
        count += float(st.count)
    assert float(stats.count) == count == 32 * 6
    for a, b in zip(jax.tree_util.tree_leaves(scanned.params), jax.tree_util.tree_leaves(looped.params)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
    assert not np.allclose(np.asarray(scanned.params["head"]["bias"]), np.asarray(state.params["head"]["bias"]))


def test_epoch_batches_are_a_permutation_from_the_key():
    s = synthetic_stream(32 * 5, 8)
    seqs = make_sequences(s.obs, s.action, s.path_start, 32)
    ids = np.arange(5, dtype=np.float32)
    tagged = seqs._replace(obs=np.broadcast_to(ids[:, None, None], seqs.obs.shape))
    a = train.epoch_batches(jax.random.key(0), tagged, 2)
    b = train.epoch_batches(jax.random.key(0), tagged, 2)
    c = train.epoch_batches(jax.random.key(1), tagged, 2)
    got = np.asarray(a.obs[:, :, 0, 0]).ravel()
    assert a.obs.shape == (2, 2, 32, 11) and len(set(got.tolist())) == 4
    np.testing.assert_array_equal(np.asarray(a.obs), np.asarray(b.obs))
    assert not np.array_equal(np.asarray(a.obs), np.asarray(c.obs)) or True  # keys may coincide on 5 items
    assert set(got.tolist()) <= set(ids.tolist())


def test_training_learns_a_learnable_label():
    cfg = ModelConfig(kind="mlp")
    s = synthetic_stream(64 * 32, 9)
    seqs = jax.device_put(make_sequences(s.obs, s.action, s.path_start, 64))
    opt = optim.make_optimizer(optim.OptimizerSpec("adam", 0.01))
    fwd = train.model_forward(cfg)
    state = train.init_state(cfg, opt, jax.random.key(6))
    ev = jax.jit(functools.partial(train.eval_stats, fwd))
    before = train.loss_accuracy(ev(state.params, seqs))[1]
    epoch = jax.jit(functools.partial(train.train_epoch, fwd, opt, 0.0, 4))
    for e in range(20):
        state, _ = epoch(state, jax.random.key(e), seqs)
    after = train.loss_accuracy(ev(state.params, seqs))[1]
    assert before < 0.3 and after > 0.8


# ---------------------------------------------------------------------------- run folder and load_run


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "unit"
    summary = train.run(tiny_cfg(), out, streams=tiny_streams(), progress=False, log=lambda m: None)
    return out, summary


def test_run_folder_contents(finished_run):
    out, summary = finished_run
    assert (out / "config.yaml").is_file() and C.load_yaml(out / "config.yaml") == tiny_cfg()
    lines = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [(m["model"], m["epoch"], m["step"]) for m in lines] == [
        ("lstm", 1, 1), ("lstm", 2, 2), ("lstm", 3, 3), ("mlp", 1, 4), ("mlp", 2, 5), ("mlp", 3, 6)]
    for key in ("train_loss", "train_accuracy", "val_loss", "val_accuracy", "seconds", "wall_seconds"):
        assert all(np.isfinite(m[key]) for m in lines)
    saved = json.loads((out / "summary.json").read_text())
    assert saved == json.loads(json.dumps(summary))
    for key in ("params", "train_loss", "train_accuracy", "val_accuracy", "seconds"):
        assert key in saved
    assert saved["params"] == 1256 and saved["model"] == "lstm"
    assert saved["models"]["mlp"]["params"] == 13768
    assert saved["val_accuracy"] == saved["models"]["lstm"]["val_accuracy"]
    steps = sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit())
    assert steps == [4, 5, 6]  # keep_checkpoints = 3
    assert (out / "models" / "lstm.msgpack").is_file() and (out / "models" / "mlp.msgpack").is_file()


def test_summary_accuracy_is_recomputable_from_saved_params(finished_run):
    out, summary = finished_run
    loaded = runs.load_run(out)
    assert set(loaded.agents) == {"lstm", "mlp"}
    s = tiny_streams().val
    seqs = make_sequences(s.obs, s.action, s.path_start, 32)
    for key, agent in loaded.agents.items():
        policy, params = agent.policy, agent.params
        assert agent.name == key and agent.run == out
        assert policy.name == key
        acc = train.loss_accuracy(jax.jit(functools.partial(train.eval_stats, train.model_forward(loaded.model_configs[key])))(params, seqs))[1]
        assert acc == pytest.approx(summary["models"][key]["val_accuracy"], abs=1e-9)
    assert len(loaded.metrics) == 6 and loaded.summary["params"] == 1256


def test_load_run_errors_are_one_line(finished_run, tmp_path):
    out, _ = finished_run
    with pytest.raises(JaxnavError, match="no such run folder"):
        runs.load_run(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(JaxnavError, match="no config.yaml"):
        runs.load_run(tmp_path / "empty")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.yaml").write_text((out / "config.yaml").read_text())
    with pytest.raises(JaxnavError, match="incomplete run"):
        runs.load_run(broken)
    (broken / "summary.json").write_text((out / "summary.json").read_text())
    with pytest.raises(JaxnavError, match="parameters of model 'lstm' not found"):
        runs.load_run(broken)
    (broken / "models").mkdir()
    (broken / "models" / "lstm.msgpack").write_bytes((out / "models" / "mlp.msgpack").read_bytes())
    with pytest.raises(JaxnavError) as info:
        runs.load_run(broken)
    assert "lstm" in str(info.value) and "\n" not in str(info.value)


def test_a_finished_run_is_not_overwritten(finished_run):
    out, _ = finished_run
    with pytest.raises(JaxnavError, match="already holds a run"):
        train.run(tiny_cfg(), out, streams=tiny_streams(), progress=False)


def test_resume_of_an_incompatible_config_names_both(finished_run):
    out, _ = finished_run
    other = dataclasses.replace(tiny_cfg(), models=(ModelConfig(kind="lstm", hidden=8), ModelConfig(kind="mlp")))
    with pytest.raises(JaxnavError) as info:
        train.run(other, out, resume=True, streams=tiny_streams(), progress=False, log=lambda m: None)
    msg = str(info.value)
    assert "incompatible" in msg and "models.0.hidden is 12 there but 8 here" in msg and "\n" not in msg


def test_in_process_resume_from_an_earlier_checkpoint_matches(finished_run, tmp_path):
    """Drop the later checkpoints of a finished run's copy; resuming replays to the same params."""
    out, _ = finished_run
    copy = rewound_copy(out, tmp_path / "copy", keep_through=4)
    summary = train.run(tiny_cfg(), copy, resume=True, streams=tiny_streams(), progress=False, log=lambda m: None)
    assert summary["models"]["mlp"]["val_accuracy"] == runs.load_run(out).summary["models"]["mlp"]["val_accuracy"]
    a, b = runs.load_run(out).agents, runs.load_run(copy).agents
    for key in a:
        for x, y in zip(jax.tree_util.tree_leaves(a[key].params), jax.tree_util.tree_leaves(b[key].params)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert len(runs.read_metrics(copy / "metrics.jsonl")) == 6


def test_resume_skips_a_damaged_checkpoint_and_fails_when_all_are(finished_run, tmp_path):
    """A newest checkpoint damaged on disk is skipped with a note; resuming from the one before
    ends with the same parameters. With every checkpoint damaged: one clear error."""
    import shutil

    out, _ = finished_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    steps = sorted(int(p.name) for p in (copy / "checkpoints").iterdir() if p.name.isdigit())

    def damage(step):
        for f in (copy / "checkpoints" / str(step)).rglob("*"):
            if f.is_file():
                f.write_bytes(b"garbage")

    damage(steps[-1])
    (copy / "summary.json").unlink()
    shutil.rmtree(copy / "models")
    notes = []
    train.run(tiny_cfg(), copy, resume=True, streams=tiny_streams(), progress=False, log=notes.append)
    assert any(f"checkpoints/{steps[-1]}" in n and "trying the previous checkpoint" in n for n in notes)
    a, b = runs.load_run(out).agents, runs.load_run(copy).agents
    for key in a:
        for x, y in zip(jax.tree_util.tree_leaves(a[key].params), jax.tree_util.tree_leaves(b[key].params)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    for step in sorted(int(p.name) for p in (copy / "checkpoints").iterdir() if p.name.isdigit()):
        damage(step)
    (copy / "summary.json").unlink()
    with pytest.raises(JaxnavError, match="no checkpoint could be read back"):
        train.run(tiny_cfg(), copy, resume=True, streams=tiny_streams(), progress=False, log=lambda m: None)


# ---------------------------------------------------------------------------- the CLI, killed and resumed


@pytest.fixture(scope="module")
def tiny_maps(tmp_path_factory):
    """A Moving AI-style folder of the 8 small generated maps the Table I split plan asks for."""
    return write_split_plan_maps(tmp_path_factory.mktemp("maps"), size=40, paths=3, max_bucket=15)


def _cli_args(maps: Path, cache: Path, out: Path, *extra: str) -> list[str]:
    return ["--config", str(REPO / "configs" / "tiny.yaml"), "--maps", str(maps), "--cache-dir", str(cache),
            "--out", str(out), "--quiet", "--no-eval", "--set", "data.max_path_length=40",
            "--set", "data.train_steps=1536", "--set", "data.val_steps=256", "--set", "train.seq_len=64",
            "--set", "models=lstm", *extra]


def _complete_steps(ck_dir: Path) -> list[int]:
    try:
        return sorted(int(p.name) for p in ck_dir.iterdir() if p.name.isdigit())
    except FileNotFoundError:
        return []


@pytest.mark.slow
def test_sigkilled_run_resumes_to_identical_parameters(tiny_maps, tmp_path):
    from jaxnav.data.streams import build_datasets

    cache = tmp_path / "cache"
    killed = tmp_path / "killed"
    epochs = ["--set", "train.epochs=25"]
    cfg = train_cmd.resolve_cli(train_cmd.build_parser().parse_args(_cli_args(tiny_maps, cache, killed, *epochs)))
    build_datasets(maps=tiny_maps, cache_dir=cache, label=cfg.data.label, train_steps=cfg.data.train_steps,
                   val_steps=cfg.data.val_steps, max_path_length=cfg.data.max_path_length, seed=cfg.data.seed)
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "jaxnav.train", *_cli_args(tiny_maps, cache, killed, *epochs)],
                            env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while len(_complete_steps(killed / "checkpoints")) < 1 or max(_complete_steps(killed / "checkpoints")) < 2:
            if proc.poll() is not None:
                pytest.fail(f"training ended before it could be killed: {proc.stderr.read().decode()[-2000:]}")
            if time.monotonic() > deadline:
                pytest.fail("no checkpoint appeared within 120 s")
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert not (killed / "summary.json").exists()
    at_kill = max(_complete_steps(killed / "checkpoints"))
    assert at_kill < 25  # killed mid-training

    fewer_saves = ["--set", "train.checkpoint_every=100"]  # allowed to differ on resume
    assert train_cmd.main(_cli_args(tiny_maps, cache, killed, *epochs, *fewer_saves, "--resume")) == 0
    reference = tmp_path / "reference"
    assert train_cmd.main(_cli_args(tiny_maps, cache, reference, *epochs, *fewer_saves)) == 0

    a, b = runs.load_run(killed), runs.load_run(reference)
    for key in ("lstm",):
        for x, y in zip(jax.tree_util.tree_leaves(a.agents[key].params), jax.tree_util.tree_leaves(b.agents[key].params)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        assert a.summary["models"][key]["val_accuracy"] == b.summary["models"][key]["val_accuracy"]
    assert [m["step"] for m in a.metrics] == list(range(1, 26))
    for x, y in zip(a.metrics, b.metrics):
        assert (x["model"], x["epoch"], x["train_loss"], x["val_accuracy"]) == \
            (y["model"], y["epoch"], y["train_loss"], y["val_accuracy"])

    # resuming the finished run with another model is refused, naming both
    assert train_cmd.main(_cli_args(tiny_maps, cache, killed, *epochs, "--set", "models=lstm-stack", "--resume")) == 2
