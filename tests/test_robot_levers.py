"""The robot's accuracy levers: the sensed teacher rules (tangent, bug), no_reversal, ensembles, windows, augments."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.errors import ConfigError
from jaxnav.robot import config as C
from jaxnav.robot import features as F
from jaxnav.robot import model as M
from jaxnav.robot import traces as T
from jaxnav.robot import training as TR
from jaxnav.robot.world import World

RES = 0.1
TEACHER = T.TeacherSettings(radius=0.15, margin=0.05, max_distance=3.5, hidden_aim="tangent")


def block_world(flip: bool) -> World:
    """A 4 x 3 m room (walls one cell thick) with a block between x 1.7 and 2.3 m that leaves only its lower side open."""
    blocked = np.zeros((30, 40), bool)
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    blocked[12:27, 17:23] = True  # y 1.2-2.7 m: the gap above (0.2 m) is too narrow for the 0.15 m disc
    return World(blocked[::-1].copy() if flip else blocked, RES)


def test_tangent_order_turns_from_the_blocked_goal_to_the_chosen_side():
    sections = np.array([3.0, 3.0, 3.0, 0.4, 0.4, 3.0, 3.0, 3.0], np.float32)  # only straight ahead is near
    assert T.tangent_order(sections, 0.0, +1, 0.75, 1.0)[:2] == [1, 2]  # +45 first, then +90
    assert T.tangent_order(sections, 0.0, -1, 0.75, 1.0)[:2] == [3, 4]
    assert T.tangent_order(sections, 0.0, +1, 0.75, 1.0)[-1] == 0  # the closed action comes last
    open_ = np.full(8, 3.0, np.float32)
    assert T.tangent_order(open_, 0.5, -1, 0.75, 1.0)[0] == 0  # within the straight band: straight
    assert T.tangent_order(open_, -1.5, +1, 0.75, 1.0)[0] == 4  # open: the action nearest the goal (-90)
    assert sorted(T.tangent_order(sections, 0.3, 1, 0.75, 1.0)) == [0, 1, 2, 3, 4]


def test_bug_order_keeps_straight_while_open_and_turns_to_face_a_goal_behind():
    open_ = np.full(8, 3.0, np.float32)
    assert T.bug_order(open_, 1.2, +1, 1.0)[0] == 0  # hidden goal at 69 deg: straight while open
    near = open_.copy()
    near[3:5] = 0.4
    assert T.bug_order(near, 1.2, -1, 1.0)[:2] == [3, 4]  # blocked ahead: the chosen side, nearest straight first
    assert T.bug_order(open_, -2.5, +1, 1.0)[0] == 4  # goal behind on the right: -90


def test_path_side_is_the_side_of_the_aim():
    assert T.path_side(0.0, 0.0, (1.0, 0.0), (0.5, 0.5)) == 1
    assert T.path_side(0.0, 0.0, (1.0, 0.0), (0.5, -0.5)) == -1


@pytest.mark.parametrize("flip", [False, True])
def test_tangent_teacher_goes_round_the_open_side_of_a_block_and_arrives(flip):
    world = block_world(flip)
    planner = T.Planner(world, TEACHER)
    start, goal = np.array([0.85, 1.55 if not flip else 1.45]), np.array([3.25, 1.55 if not flip else 1.45])
    assert not planner.in_sight(*start, *goal)  # the goal is hidden behind the block
    found = T.astar(planner.inflated, (int(start[1] / RES), int(start[0] / RES)), (int(goal[1] / RES), int(goal[0] / RES)))
    path = T.cell_centres(found.cells, RES)
    tr = T.drive_trace(planner, path[0], path[-1], path, 0.0)
    assert np.hypot(*(tr.poses[-1, :2] - tr.goal)) < TEACHER.goal_radius  # arrived
    first_turn = next(int(a) for a in tr.actions if a != 0)
    open_side_turns = (3, 4) if not flip else (1, 2)  # the open side is below (right) / above (left) when flipped
    assert first_turn in open_side_turns
    low = tr.poses[:, 1].min() if not flip else world.size_m[1] - tr.poses[:, 1].max()
    assert low < 1.2  # it passed below (above, flipped) the block


def reversals(tr: T.Trace, k: int) -> list[int]:
    """Steps of a trace that turn against a turn made within the previous ``k`` steps."""
    sign = [0 if a == 0 else math.copysign(1, F.ACTION_ANGLES[a]) for a in tr.actions]
    out = []
    for t in range(len(sign)):
        back = [s for s in sign[max(t - k, 0):t] if s]
        if sign[t] and back and back[-1] != sign[t]:
            out.append(t)
    return out


def test_no_reversal_turns_back_only_where_straight_is_unsafe():
    world = block_world(False)
    teacher = dataclasses.replace(TEACHER, hidden_aim="farthest", no_reversal=2)
    step = teacher.speed * teacher.dt
    plain = T.make_traces(T.Planner(world, dataclasses.replace(teacher, no_reversal=0)), 400, seed=3)
    assert sum(len(reversals(tr, 2)) for tr in plain) > 0  # the plain teacher does turn back
    planner = T.Planner(world, teacher)
    for tr in T.make_traces(planner, 400, seed=3):
        for t in reversals(tr, 2):
            x, y, h = (float(v) for v in tr.poses[t])
            assert not planner.segment_safe(x, y, h, step)  # straight was unsafe: the reversal was forced


def test_new_switches_reject_bad_values_in_one_line():
    for key, value in (("teacher.hidden_aim", "wander"), ("teacher.tangent_clear", 0), ("teacher.hidden_band", -1),
                       ("teacher.no_reversal", -1), ("train.label_smoothing", 1), ("train.input_noise", -0.1),
                       ("train.ensemble", 0), ("train.windows", 0), ("train.windows", 31), ("model.angle_gain", 0)):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as err:
            C.load(None, [f"{key}={value}"])
        assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="train.heading_jitter = 2: expected true or false"):
        C.load(None, ["train.heading_jitter=2"])


def test_ensemble_averages_the_members_logits_and_steps_like_its_sequences():
    keys = jax.random.split(jax.random.key(0), 3)
    stacked = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *[M.init_params(k, 5) for k in keys])
    x = jax.random.normal(jax.random.key(1), (2, 6, F.NUM_FEATURES))
    reset = jnp.zeros((2, 6), bool).at[:, 0].set(True).at[1, 3].set(True)
    assert M.members(stacked) == 3 and M.members(M.init_params(keys[0], 5)) == 0
    seq = jax.jit(lambda p: M.sequence_logits(p, M.Scaling(), x, reset))
    ens = seq(stacked)
    each = [seq(jax.tree_util.tree_map(lambda a, i=i: a[i], stacked)) for i in range(3)]
    np.testing.assert_allclose(ens, np.mean(each, 0), rtol=1e-5, atol=1e-6)
    step = jax.jit(lambda c, xt: M.step_logits(stacked, M.Scaling(), c, xt))
    carry, steps = M.carry_for(stacked, (2,)), []
    for t in range(3):  # no reset within the first 3 steps
        carry, logits = step(carry, x[:, t])
        steps.append(logits)
    np.testing.assert_allclose(np.stack(steps, 1), ens[:, :3], rtol=1e-5, atol=1e-6)


def test_windows_cut_the_same_samples_shifted_and_mirror_doubles():
    n = 25
    ds = T.Dataset(np.arange(n * 12, dtype=np.float32).reshape(n, 12) % 4, np.arange(n, dtype=np.int32) % 5,
                   np.arange(n) % 9 == 0)
    one = TR.training_sequences(ds, 10, 1)
    three = TR.training_sequences(ds, 10, 3)
    assert one.x.shape[0] == 3 and three.x.shape[0] == 3 + 3 + 2
    assert three.y[3, 0] == ds.labels[3] and three.reset[3, 0]  # the second cut starts 10 // 3 = 3 steps in
    assert int(three.mask.sum()) == n + (n - 3) + (n - 6)
    both = TR.training_sequences(ds, 10, 2, mirrored=True)
    assert both.x.shape[0] == 2 * (3 + 2)  # cuts at 0 and 5 steps, each also mirrored


def test_training_augments_touch_only_their_inputs():
    x = np.random.default_rng(2).uniform(0.5, 3.0, (4, 5, 12)).astype(np.float32)
    turned = np.asarray(jax.jit(TR.turned_headings)(jax.random.key(3), x))
    np.testing.assert_array_equal(np.delete(np.asarray(turned), F.HEADING, -1), np.delete(np.asarray(x), F.HEADING, -1))
    diff = np.asarray(turned[..., F.HEADING] - x[..., F.HEADING])
    wrapped = (diff + np.pi) % (2 * np.pi) - np.pi
    assert np.allclose(wrapped, wrapped[:, :1], atol=1e-5)  # one turn a sequence
    assert (np.abs(turned[..., F.HEADING]) <= np.pi).all()
    noisy = np.asarray(jax.jit(TR.noisy_inputs, static_argnums=2)(jax.random.key(4), x, 0.1))
    np.testing.assert_array_equal(noisy[..., F.ANGLE:], x[..., F.ANGLE:])
    assert not np.allclose(noisy[..., :F.DISTANCE + 1], x[..., :F.DISTANCE + 1])


@pytest.mark.slow
def test_an_ensemble_run_trains_saves_and_drives(tmp_path):
    from jaxnav.robot.evaluation import evaluate_run

    data = {"map": {"width_m": 4.0, "height_m": 3.0, "resolution": 0.1, "furniture_per_room": 2},
            "teacher": {"radius": 0.15, "margin": 0.05, "max_distance": 3.5},
            "data": {"train_samples": 80, "val_samples": 30},
            "train": {"seq_len": 10, "batch_size": 4, "epochs": 2, "augment": "mirror", "ensemble": 2, "windows": 2,
                      "heading_jitter": True, "input_noise": 0.05, "label_smoothing": 0.1},
            "eval": {"bins": [0.5, 1.5, 3.0], "problems_per_bin": 1, "min_budget": 5, "budget_factor": 1.5}}
    cfg = C.from_dict(data)
    summary = TR.run(cfg, tmp_path / "run", progress=False, log=lambda *_: None)
    _, params = TR.load_run(tmp_path / "run")
    assert M.members(params) == 2 and params["lstm"]["wh"].shape == (2, 12, 48)
    _, va = TR.datasets(cfg)
    seqs = TR.make_sequences(va, cfg.train.seq_len)
    nll, correct, count = (float(v) for v in TR.loss_and_stats(params, TR.scaling_of(cfg), 0.0, seqs)[1])
    assert correct / count == pytest.approx(summary["val_accuracy"])  # the kept score is the averaged logits'
    payload = evaluate_run(tmp_path / "run", plots=False)
    assert payload["summary"]["all"]["problems"] == 2


def test_goal_reach_reads_the_sections_at_the_goal_angle():
    x = np.zeros((4, F.NUM_FEATURES), np.float32)
    x[:, F.SECTIONS] = np.arange(1.0, 9.0)  # section s reaches s + 1 m; centres at -78.75 + 22.5 s deg
    x[:, F.DISTANCE] = 4.5
    x[0, F.ANGLE] = 0.0  # straight ahead: half-way between sections 3 and 4, 4.5 m: the goal just reached
    x[1, F.ANGLE] = math.radians(-78.75)  # on section 0's centre: 1 m of 4.5 m
    x[2, F.ANGLE] = math.radians(120.0)  # behind the scanner
    x[3, F.ANGLE], x[3, F.HEADING] = math.radians(80.0), math.radians(80.0)  # world bearing = heading: ahead
    got = np.asarray(M.goal_reach(jnp.asarray(x)))
    np.testing.assert_allclose(got[:3], [0.0, math.log(1.05 / 4.55) / 3, -1.0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(M.goal_reach(jnp.asarray(x[3:]), world_angle=True)), [0.0], atol=1e-6)
    scaling = M.Scaling(goal_section=True)
    assert M.input_size(scaling) == 13 and M.scale_inputs(jnp.asarray(x), scaling).shape == (4, 13)
    params = M.init_params(jax.random.key(0), 12, M.input_size(scaling))
    assert M.step_logits(params, scaling, M.init_carry(12, (4,)), jnp.asarray(x))[1].shape == (4, F.NUM_ACTIONS)
