"""DAgger's device teacher (issue 18): the window planner's labels inside the jitted rollout against its NumPy twin,
per-step and per-problem mixing, the settings' errors, and a DAgger run with it resumed to identical parameters."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest
from conftest import rewound_copy, write_split_plan_maps

from jaxnav.agents import field as F
from jaxnav.agents.coarse import CoarseConfig
from jaxnav.agents.config import ModelConfig
from jaxnav.agents.networks import init_params, make_policy
from jaxnav.agents.window import WindowConfig
from jaxnav.errors import ConfigError
from jaxnav.maps.mapio import GridMap
from jaxnav.sim.bank import build_bank
from jaxnav.sim.rollout import rollout
from jaxnav.sim.rules import Protocol
from jaxnav.testing.window import NumpyFieldPlanner
from jaxnav.training import config as C
from jaxnav.training import device_teacher as D

WINDOW = WindowConfig(size=16, sweeps=2)
LEARNER = ModelConfig(kind="lstm", hidden=4)


def _world(seed: int, per_map: int = 3):
    from conftest import random_scenarios

    rng = np.random.default_rng(seed)
    maps = [rng.random((22, 24)) < 0.22, rng.random((20, 21)) < 0.27]
    batch = random_scenarios(maps, per_map, rng, accept=lambda length, cells: length > 6)
    return maps, batch, build_bank([GridMap(f"m{i}", b) for i, b in enumerate(maps)])


def _masked_move(logits, legal):
    return int(np.argmax(np.where(legal, logits, -1e9))) if legal.any() else int(np.argmax(logits))


TWO_LEVEL = dataclasses.replace(WINDOW, coarse=CoarseConfig(size=8, block=4, sweeps=1, wall_cost=3.0))


@pytest.mark.parametrize("window", [WINDOW, dataclasses.replace(WINDOW, unknown_cost=(0.3, 0.25, 0.1, -0.05, -0.02)),
                                    TWO_LEVEL], ids=["free-space", "costed", "two-level"])
def test_labels_equal_the_numpy_twin_along_the_mixed_walks(window):
    """beta 0.5, a coin per step: at every step of every walk the label is NumpyFieldPlanner's move (masked to the
    legal moves) on the same observations, and the walk takes the label exactly where the teacher executed (the
    teacher's field free-space, or priced by a learned cost map)."""
    maps, batch, bank = _world(3)
    params = init_params(LEARNER, jax.random.key(1))
    out = D.collect(make_policy(LEARNER), params, window, bank, batch, Protocol.strict(), 0.5, jax.random.key(7))
    assert 0.2 < out.by_teacher.sum() / out.active.sum() < 0.8
    for i in range(len(batch.goal)):
        twin = NumpyFieldPlanner(window.size, window.sweeps, window.border, window.unknown_cost, window.coarse)
        steps = np.flatnonzero(out.active[i])
        assert (steps == np.arange(len(steps))).all()
        for t in steps:
            obs = out.obs[i, t]
            twin.step(obs)
            legal = obs[:8] > 0
            assert out.label[i, t] == _masked_move(twin.logits(), legal), (i, t)
            if t + 1 in steps:  # the next observation's previous move is the one executed
                taken = int(out.obs[i, t + 1][10])
                if out.by_teacher[i, t]:
                    assert taken == out.label[i, t]


def test_beta_one_is_the_field_policy_and_beta_zero_the_learner():
    maps, batch, bank = _world(4)
    params = init_params(LEARNER, jax.random.key(2))
    policy = make_policy(LEARNER)
    teacher = D.collect(policy, params, WINDOW, bank, batch, Protocol.strict(), 1.0, jax.random.key(0))
    assert (teacher.by_teacher == teacher.active).all()
    planner = rollout(F.field_policy(WINDOW), {}, bank, batch, Protocol.strict())
    np.testing.assert_array_equal(teacher.success, planner.success)
    np.testing.assert_array_equal(teacher.active.sum(axis=1), planner.steps)
    learner = D.collect(policy, params, WINDOW, bank, batch, Protocol.strict(), 0.0, jax.random.key(0))
    assert not learner.by_teacher.any()
    alone = rollout(policy, params, bank, batch, Protocol.strict())
    np.testing.assert_array_equal(learner.success, alone.success)
    np.testing.assert_array_equal(learner.active.sum(axis=1), alone.steps)
    steps = D.to_steps(learner)
    assert len(steps.action) == learner.active.sum() and steps.path_start.sum() == (learner.active[:, 0]).sum()


def test_a_planner_learner_shares_its_window_with_the_teacher_bit_for_bit():
    maps, batch, bank = _world(6, per_map=2)
    model = ModelConfig(kind="planner-lstm", hidden=3, window=WINDOW, field_prior=2.0)
    args = (make_policy(model), init_params(model, jax.random.key(4)), WINDOW, bank, batch, Protocol.strict(), 0.5,
            jax.random.key(5))
    own, shared = D.collect(*args), D.collect(*args, shared=True)
    for a, b in zip(own, shared):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("mixing", ["step", "problem"])
def test_streamed_walks_label_the_same_steps_as_the_scan(mixing):
    """Through a few slots (a finished walk's slot takes the next problem) every walk is keyed, executed and labelled
    as in the one scan over all problems: the same active steps, observations, labels, executors and successes."""
    maps, batch, bank = _world(5, per_map=4)
    args = (make_policy(LEARNER), init_params(LEARNER, jax.random.key(0)), WINDOW, bank, batch, Protocol.strict(), 0.5,
            jax.random.key(3))
    scan = D.collect(*args, mixing=mixing, slots=None)
    for slots in (1, 3):
        stream = D.collect(*args, mixing=mixing, slots=slots)
        np.testing.assert_array_equal(stream.active, scan.active)
        np.testing.assert_array_equal(stream.success, scan.success)
        for a, b in zip(stream[:4], scan[:4]):
            np.testing.assert_array_equal(a[scan.active], b[scan.active])
        for a, b in zip(D.to_steps(stream), D.to_steps(scan)):
            np.testing.assert_array_equal(a, b)
    assert scan.by_teacher.any() and (scan.active & ~scan.by_teacher).any()


def three_device_check():
    """Run in a process with three host devices (:func:`test_split_over_three_devices_labels_the_same_steps`)."""
    assert len(jax.devices()) == 3
    maps, batch, bank = _world(5, per_map=4)  # 8 problems: 3 + 3 + 2 and a padding row
    assert len(batch.goal) % 3
    args = (make_policy(LEARNER), init_params(LEARNER, jax.random.key(0)), WINDOW, bank, batch, Protocol.strict(), 0.5,
            jax.random.key(3))
    for mixing in ("step", "problem"):
        for slots in (None, 2):
            one = D.collect(*args, mixing=mixing, slots=slots, devices=jax.devices()[:1])
            three = D.collect(*args, mixing=mixing, slots=slots)
            assert one.by_teacher.any() and (one.active & ~one.by_teacher).any()
            for a, b in zip(one, three, strict=True):
                assert a.shape == b.shape
                np.testing.assert_array_equal(a, b)
    print("three devices label as one")


def test_split_over_three_devices_labels_the_same_steps():
    """The round's problems split over the local devices (each streaming its slice through its own slots; a padding
    row when they do not divide) give every walk the labels, executors and outcome of one device, bit for bit."""
    import os
    import subprocess
    import sys

    from conftest import REPO, xla_env

    env = xla_env({**os.environ, "JAX_PLATFORMS": "cpu"}, devices=3)
    code = "import sys; sys.path.insert(0, 'tests'); import test_device_teacher; test_device_teacher.three_device_check()"
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "three devices label as one" in proc.stdout


def test_problem_mixing_keeps_one_executor_per_walk():
    maps, batch, bank = _world(5, per_map=6)
    out = D.collect(make_policy(LEARNER), init_params(LEARNER, jax.random.key(0)), WINDOW, bank, batch,
                    Protocol.strict(), 0.5, jax.random.key(3), mixing="problem")
    per_walk = [set(out.by_teacher[i, out.active[i]].tolist()) for i in range(len(batch.goal))]
    assert all(len(s) == 1 for s in per_walk) and {True} in per_walk and {False} in per_walk


@pytest.mark.parametrize("changes, needle", [
    ({"teacher": "window", "beta": 1.5}, "dagger.beta"), ({"teacher": "window", "beta_decay": -0.1}, "dagger.beta_decay"),
    ({"teacher": "window", "mixing": "episode"}, "dagger.mixing"), ({"teacher": "dstar-lite", "mixing": "step"},
                                                                    "dagger.mixing"),
    ({"teacher": "window", "window": {"size": 24}}, "dagger.window.size"),
    ({"teacher": "window", "window": {"sweeps": 0}}, "dagger.window.sweeps")])
def test_bad_dagger_settings_are_one_line_errors_naming_the_key(changes, needle):
    with pytest.raises(ConfigError) as err:
        C.from_dict({"dagger": {"rounds": 1, **changes}})
    assert needle in str(err.value) and "\n" not in str(err.value)


@pytest.mark.slow
@pytest.mark.parametrize("window", [WINDOW, TWO_LEVEL], ids=["one-level", "two-level"])
def test_a_dagger_run_with_the_device_teacher_resumes_to_identical_parameters(tmp_path, window):
    """Train (2 supervised epochs, then a device-teacher round, its window one- or two-level); then drop the
    checkpoints after epoch 1 of a copy and resume it: the same parameters, bit for bit."""
    from jaxnav.training import runs
    from jaxnav.training import trainer as train
    from tests.test_train import synthetic_stream

    maps = write_split_plan_maps(tmp_path / "maps", size=28, paths=3, max_bucket=8)
    model = LEARNER
    base = C.Config(name="dt", models=(model,))
    cfg = C.validate(dataclasses.replace(
        base, data=dataclasses.replace(base.data, maps=str(maps), max_path_length=25.0),
        train=dataclasses.replace(base.train, seq_len=16, batch_size=2, epochs=2, optimizer="adam",
                                  learning_rate=0.03, checkpoint_every=1, align_paths=True),
        dagger=C.DaggerConfig(rounds=1, problems=6, beta=0.6, beta_decay=0.5, teacher="window", mixing="step",
                              window=window, epochs=1, learning_rate=0.01)))
    streams = train.Streams(synthetic_stream(160, 1), synthetic_stream(48, 2))
    out = tmp_path / "a"
    summary = train.run(cfg, out, streams=streams, progress=False, log=lambda m: None)
    rounds = summary["dagger"][model.model_key]["rounds"]
    assert len(rounds) == 1 and rounds[0]["new_steps"] > 0 and rounds[0]["mixing"] == "step"
    assert 0 < rounds[0]["teacher_steps"] < rounds[0]["new_steps"]  # a coin per step: both executed
    copy = rewound_copy(out, tmp_path / "b", keep_through=1)
    train.run(cfg, copy, resume=True, streams=streams, progress=False, log=lambda m: None)
    a, b = runs.load_run(out).agents[model.model_key].params, runs.load_run(copy).agents[model.model_key].params
    before = init_params(model, jax.random.key(0))
    assert jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(before)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
