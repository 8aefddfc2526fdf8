"""Trace datasets: labels consistent with the motion, replay reproduces the path, the authors' switches."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.robot import features as F
from jaxnav.robot import lidar
from jaxnav.robot import traces as T
from jaxnav.robot.world import Pose, office_floor, segment_hits


@pytest.fixture(scope="module")
def small():
    world = office_floor(0, 4.0, 3.0, 0.1, rooms_per_side=0, furniture_per_room=2)
    teacher = T.TeacherSettings(radius=0.15, margin=0.05, max_distance=3.5)
    planner = T.Planner(world, teacher)
    return world, teacher, planner, T.make_traces(planner, 120, seed=5)


def test_replay_gives_the_same_path_without_collisions(small):
    world, teacher, _, traces = small
    step = teacher.speed * teacher.dt
    turned = []
    for tr in traces:
        x, y, h = (float(v) for v in tr.poses[0])
        for k, a in enumerate(tr.actions):
            h = math.remainder(h + F.ACTION_ANGLES[a], 2 * math.pi)
            turned.append((x, y, h))
            x, y = x + step * math.cos(h), y + step * math.sin(h)
            np.testing.assert_allclose([x, y], tr.poses[k + 1, :2], atol=1e-4)
            assert abs(math.remainder(h - tr.poses[k + 1, 2], 2 * math.pi)) < 1e-4
    p = jnp.asarray(np.asarray(turned, np.float32))
    check = jax.jit(jax.vmap(lambda q: segment_hits(world.blocked, world.resolution, teacher.radius,
                                                    Pose(q[0], q[1], q[2]), step)))
    assert not np.asarray(check(p)).any()  # the exact disc check agrees: no step of a trace collides


def test_most_traces_reach_the_goal(small):
    _, teacher, _, traces = small
    reached = [np.hypot(*(tr.poses[-1, :2] - tr.goal)) < teacher.goal_radius for tr in traces]
    assert np.mean(reached) >= 0.8


def test_labels_default_yaw_and_faithful_switches(small):
    _, _, _, traces = small
    tr = max(traces, key=lambda t: len(t.actions))
    plain = T.labels_of(tr, T.LabelSettings())
    assert np.array_equal(plain, tr.actions)
    assert np.array_equal(T.labels_of(tr, T.LabelSettings(from_yaw=True)), tr.actions)  # wrapped yaw = commands
    lagged = T.labels_of(tr, T.LabelSettings(lag=1))
    assert lagged[0] == 0 and np.array_equal(lagged[1:], tr.actions[:-1])
    # unwrapped yaw: a step across +-pi turns into a +-90 deg label
    yaws = [3.0, 3.0 + math.pi / 4 - 2 * math.pi, 3.0 + 3 * math.pi / 4 - 2 * math.pi]
    fake = T.Trace(np.array([[0, 0, y] for y in yaws], np.float32),
                   np.array([1, 1], np.int32), np.zeros(2, np.float32), np.zeros((1, 2), np.float32))
    assert T.labels_of(fake, T.LabelSettings(from_yaw=True, wrap_yaw=False)).tolist() == [4, 2]
    assert T.labels_of(fake, T.LabelSettings(from_yaw=True)).tolist() == [1, 2]


def test_dataset_states_match_the_traces(small):
    world, teacher, _, _ = small
    scan = lidar.ScanSettings(resolution=world.resolution)
    ds = T.build_dataset(world, teacher, T.LabelSettings(), scan, 150, seed=5)
    assert ds.states.shape == (150, 12) and ds.labels.shape == (150,) and ds.trace_start[0]
    traces = T.make_traces(T.Planner(world, teacher), 150, seed=5)
    tr = traces[0]
    n = len(tr.actions)
    sm = lidar.prepare(world.blocked, world.resolution)
    picks = [0, n // 2, n - 1]
    q = tr.poses[picks]
    ranges = np.asarray(lidar.make_scanner(sm, scan)(Pose(*(jnp.asarray(q[:, i]) for i in range(3)))))
    for j, k in enumerate(picks):
        np.testing.assert_allclose(ds.states[k, :8], F.section_means(ranges[j:j + 1], 8, np)[0], atol=1e-4)
        d, a = F.goal_terms(tr.poses[k, 0], tr.poses[k, 1], tr.poses[k, 2], *tr.goal, "relative", np)
        np.testing.assert_allclose(ds.states[k, 8:11], [d, a, tr.poses[k, 2]], atol=1e-5)
        assert ds.states[k, 11] == (0 if k == 0 else tr.actions[k - 1])
    assert np.array_equal(ds.labels[:n], tr.actions)
    rounded = T.trace_states(ds.states[:n, :8], tr, tr.actions, T.LabelSettings(round_ranges=True))
    np.testing.assert_array_equal(rounded[:, :8], np.round(ds.states[:n, :8]))
    np.testing.assert_array_equal(rounded[:, 8:], ds.states[:n, 8:])


def test_cached_dataset_round_trip(tmp_path):
    calls = []

    def make():
        calls.append(1)
        return T.Dataset(np.ones((3, 12), np.float32), np.arange(3, dtype=np.int32), np.array([True, False, False]))

    a = T.cached_dataset(tmp_path, {"k": 1}, make)
    b = T.cached_dataset(tmp_path, {"k": 1}, make)
    assert len(calls) == 1 and np.array_equal(a.states, b.states) and np.array_equal(a.labels, b.labels)
    T.cached_dataset(tmp_path, {"k": 2}, make)
    assert len(calls) == 2


def test_problems_on_a_large_map_fall_back_to_a_local_goal():
    blocked = np.zeros((150, 150), bool)
    world = office_floor(0, 4.0, 3.0, 0.1)._replace(blocked=blocked, resolution=1.0)
    planner = T.Planner(world, T.TeacherSettings(radius=0.3, margin=0.0))
    rng = np.random.default_rng(0)
    for _ in range(5):  # uniform pairs 1-3 cells apart in 22,500 cells are rare: the fallback finds them
        start, goal, _, length = planner.sample_problem(rng, 1.0, 3.0, tries=20)
        assert 1.0 <= np.hypot(*(goal - start)) < 3.0 and length >= np.hypot(*(goal - start)) - 1e-6


def test_perturbed_traces_label_the_teachers_choice(small):
    world, teacher, _, _ = small
    noisy = dataclasses.replace(teacher, perturb=0.4)
    traces = T.make_traces(T.Planner(world, noisy), 120, seed=5)
    executed = np.concatenate([tr.actions for tr in traces])
    taught = np.concatenate([tr.taught for tr in traces])
    assert 0.1 < (executed != taught).mean() < 0.5  # some steps were perturbed, most not
    tr = max(traces, key=lambda t: int((t.actions != t.taught).sum()))
    np.testing.assert_array_equal(T.labels_of(tr, T.LabelSettings()), tr.taught)
    turns = np.asarray(F.ACTION_ANGLES)[tr.actions]  # the poses follow the executed actions
    np.testing.assert_allclose(np.cos(tr.poses[1:, 2]), np.cos(tr.poses[:-1, 2] + turns), atol=1e-4)
    states = T.trace_states(np.zeros((len(tr.actions), 8), np.float32), tr, tr.taught, T.LabelSettings())
    np.testing.assert_array_equal(states[1:, 11], tr.actions[:-1])  # the previous input: what the robot did
