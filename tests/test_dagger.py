"""Issue 10: the extra inputs, the masked loss, the online teacher and one DAgger round (tiny maps, seconds)."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.agents.config import ModelConfig, input_size, scale_obs, scale_obs_np
from jaxnav.agents.networks import param_count, param_shapes
from jaxnav.errors import JaxnavError
from jaxnav.maps.generators import MapSpec, generate_pair
from jaxnav.planning.online import run_planner
from jaxnav.planning.optimal import distance_field, field_actions
from jaxnav.planning.teacher import teacher_labels
from jaxnav.sim.rules import mask_own_moves
from jaxnav.training import dagger, optim
from jaxnav.training.config import Config, DaggerConfig, DataConfig, from_dict
from jaxnav.training.trainer import (
    Sequences,
    TrainState,
    batch_stats,
    init_state,
    make_sequences,
    masked_forward,
    programs_for,
)

EXTRA = ("goal-sincos", "goal-rel-prev", "distance-bounded")


# ---------------------------------------------------------------------------- inputs


def test_parameter_counts_old_unchanged_new_within_budget():
    assert param_count(param_shapes(ModelConfig(kind="lstm"))) == 1256
    assert param_count(param_shapes(ModelConfig(kind="lstm", extra_inputs=EXTRA))) == 1256 + 5 * 48
    assert param_count(param_shapes(ModelConfig(kind="lstm", extra_inputs=("prev-onehot",)))) == 1640
    assert input_size(ModelConfig(extra_inputs=EXTRA + ("prev-onehot",))) == 11 + 13


def test_extra_inputs_values_and_numpy_twin():
    cfg = ModelConfig(extra_inputs=EXTRA + ("prev-onehot",), distance_scale=20.0)
    angle, dist, prev = 0.3, 20.0, 2  # prev move 2 = S, at +90 deg
    obs = np.array([1, 2, 3, 4, 5, 6, 7, 8, angle, dist, prev], np.float32)
    x = np.asarray(scale_obs(cfg, obs))
    assert x.shape == (24,)
    np.testing.assert_allclose(x[11:13], [math.sin(angle), math.cos(angle)], atol=1e-6)
    np.testing.assert_allclose(x[13:15], [math.sin(angle - math.pi / 2), math.cos(angle - math.pi / 2)], atol=1e-6)
    np.testing.assert_allclose(x[15], 0.5, atol=1e-6)
    np.testing.assert_array_equal(x[16:], np.eye(8)[prev])
    np.testing.assert_allclose(scale_obs_np(cfg, obs), x, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(scale_obs(ModelConfig(), obs)), scale_obs_np(ModelConfig(), obs))


def test_extra_inputs_config_errors():
    with pytest.raises(JaxnavError, match="extra_inputs"):
        ModelConfig(extra_inputs=("bogus",)).validate()
    with pytest.raises(JaxnavError, match="train.loss"):
        from_dict({"train": {"loss": "hinge"}})
    with pytest.raises(JaxnavError, match="dagger.teacher"):
        from_dict({"dagger": {"teacher": "oracle"}})
    cfg = from_dict({"models": [{"kind": "lstm", "extra_inputs": list(EXTRA)}], "dagger": {"rounds": 2}})
    assert cfg.models[0].extra_inputs == EXTRA and cfg.dagger.rounds == 2
    assert Config().dagger.rounds == 0 and Config().train.loss == "full"  # defaults: today's behaviour


# ---------------------------------------------------------------------------- masked loss


def _seqs(rng, legal_all=False):
    obs = rng.uniform(0, 3, (2, 5, 11)).astype(np.float32)
    obs[..., :8] = np.where(rng.random((2, 5, 8)) < 0.4, 0.0, obs[..., :8])
    obs[..., 0] = 1.0  # move 0 always legal
    action = np.zeros((2, 5), np.int32)
    return Sequences(jnp.asarray(obs), jnp.asarray(action), jnp.zeros((2, 5), bool), jnp.ones((2, 5), bool))


def test_masked_loss_ignores_illegal_logits():
    seqs = _seqs(np.random.default_rng(0))
    illegal = np.asarray(seqs.obs[..., :8] <= 0)
    assert illegal.any()
    base = jnp.asarray(np.random.default_rng(1).normal(size=(2, 5, 8)), jnp.float32)
    noise = jnp.where(illegal, 50.0 * jnp.asarray(np.random.default_rng(2).normal(size=(2, 5, 8))), 0.0)
    fwd = masked_forward(lambda p, obs, reset: p)
    a, b = batch_stats(fwd, base, seqs), batch_stats(fwd, base + noise, seqs)
    np.testing.assert_allclose([a.loss_sum, a.correct], [b.loss_sum, b.correct], rtol=1e-6)
    grad = jax.grad(lambda p: batch_stats(fwd, p, seqs).loss_sum)(base)
    assert np.all(np.asarray(grad)[illegal] == 0) and np.abs(np.asarray(grad)[~illegal]).sum() > 0
    full = batch_stats(lambda p, obs, reset: p, base + noise, seqs)  # the plain loss does see them
    assert not np.isclose(float(full.loss_sum), float(b.loss_sum))
    assert np.all(np.asarray(mask_own_moves(base, seqs.obs))[illegal] < -1e8)


# ---------------------------------------------------------------------------- teacher


def _random_map(seed=0, size=40):
    rng = np.random.default_rng(seed)
    blocked = rng.random((size, size)) < 0.25
    free = np.argwhere(~blocked)
    return blocked, free, rng


@pytest.mark.parametrize("name", ["dstar-lite", "replan-astar"])
def test_teacher_labels_equal_the_planner_on_its_own_walk(name):
    blocked, free, rng = _random_map()
    starts, goals = free[rng.choice(len(free), 12)], free[rng.choice(len(free), 12)]
    res = run_planner(name, blocked, starts, goals, 400, record_cells=True)
    checked = 0
    for i in range(12):
        n = int(res.steps[i])
        cells = res.cells[i, : n + 1]
        if n == 0:
            continue
        labels = teacher_labels(name, blocked, cells[:n], goals[i])
        np.testing.assert_array_equal(labels, dagger.moves_of(cells))
        checked += 1
    assert checked >= 8


def test_teacher_labels_use_only_sensed_walls_and_field_knows_all():
    blocked = np.zeros((9, 9), bool)
    blocked[1:8, 4] = True  # a wall between start and goal, open at rows 0 and 8
    walk = np.array([[4, 1], [4, 2], [4, 3]])
    goal = (4, 7)
    online = teacher_labels("dstar-lite", blocked, walk, goal)
    field = teacher_labels("field", blocked, walk, goal)
    assert online[0] == 0  # E: straight at the goal, the wall beyond the first cells is not known yet
    np.testing.assert_array_equal(field, field_actions(blocked, distance_field(blocked, goal), goal, walk))
    assert field[0] != 0  # the full map's optimum already turns away from the wall


# ---------------------------------------------------------------------------- one round


def test_one_dagger_round_grows_data_and_changes_params():
    pairs = [generate_pair(MapSpec("random", 25, 0, size=32), seed=3)]
    model = ModelConfig(kind="lstm", hidden=4, extra_inputs=EXTRA)
    cfg = Config(data=DataConfig(max_path_length=30.0),
                 dagger=DaggerConfig(rounds=1, problems=16, beta=0.5, teacher="dstar-lite", epochs=1))
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, seq_len=16, loss="masked"))
    opt = optim.OptimizerSpec("adam", 0.01)
    programs, _ = programs_for(model, opt, 0.0, 2, "masked")
    state = init_state(model, optim.make_optimizer(opt), jax.random.key(0))
    problems = dagger.draw_problems(pairs, 6, 30.0, np.random.default_rng(0))
    walks = dagger.teacher_walks("field", pairs, problems)
    base = dagger.label_walks("field", pairs, problems, walks, {})
    seen = {}

    def train_epochs(st, steps, r):
        seen["steps"] = len(steps.action)
        seqs = make_sequences(steps.obs, steps.action, steps.path_start, 16)
        st, _ = programs.epoch(TrainState(st.params, st.opt_state), jax.random.key(r), seqs)
        return st, {}

    new_state, agg, infos = dagger.run_rounds(cfg, model, state, base, pairs, train_epochs, lambda m: None)
    assert len(agg.action) == seen["steps"] > len(base.action)
    assert infos[0]["new_steps"] == len(agg.action) - len(base.action)
    assert agg.path_start.sum() > base.path_start.sum()
    assert (agg.action >= 0).all() and (agg.action < 8).all()
    before, after = jax.tree_util.tree_leaves(state.params), jax.tree_util.tree_leaves(new_state.params)
    assert any(not np.allclose(a, b) for a, b in zip(before, after))


def test_last_paths_keeps_whole_newest_paths():
    steps = dagger.Steps(np.zeros((6, 11), np.float32), np.arange(6, dtype=np.int32),
                         np.array([1, 0, 0, 1, 0, 1], bool))
    kept = dagger.last_paths(steps, 3)
    np.testing.assert_array_equal(kept.action, [3, 4, 5])
    assert dagger.last_paths(steps, 0) is steps


# ---------------------------------------------------------------------------- GRU (lever 4: capacity)


@pytest.mark.parametrize("kind", ["gru", "gru-stack"])
def test_gru_fast_paths_equal_flax_and_numpy(kind):
    from jaxnav.agents.networks import flax_policy, init_params, make_policy, sequence_logits
    from jaxnav.testing.networks import numpy_policy
    from jaxnav.training.trainer import policy_sequence_logits

    cfg = ModelConfig(kind=kind, hidden=5, extra_inputs=("goal-sincos",))
    params = init_params(cfg, jax.random.key(1))
    h, n_in = 5, 13
    per_layer = 3 * (n_in * h + h) + 2 * h * h + h * h + h
    assert param_count(params) == per_layer + (cfg.stack_layers - 1) * (per_layer + 3 * (h - n_in) * h) * (
        kind == "gru-stack") + 8 * h + 8
    rng = np.random.default_rng(0)
    obs = rng.uniform(0, 5, (7, 11)).astype(np.float32)
    obs[:, 10] = rng.integers(0, 8, 7)
    reset = np.zeros(7, bool)
    reset[[0, 4]] = True
    fast = policy_sequence_logits(make_policy(cfg), params, obs, reset)
    ref = policy_sequence_logits(flax_policy(cfg), params, obs, reset)
    seq = sequence_logits(cfg, params, obs[None], reset[None])[0]
    np.testing.assert_allclose(fast, ref, atol=1e-5)
    np.testing.assert_allclose(seq, ref, atol=1e-5)
    init, apply_np = numpy_policy(cfg, params)
    carry = init()
    for t in range(7):
        carry = init() if reset[t] else carry
        carry, logits = apply_np(carry, obs[t])
        np.testing.assert_allclose(logits, np.asarray(ref[t]), atol=1e-5)
