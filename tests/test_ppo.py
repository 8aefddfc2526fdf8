"""Recurrent PPO (jaxnav.training): the environment, GAE, the update, the run folder, resume, devices."""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.agents.config import ModelConfig, feature_size, has_memory
from jaxnav.agents.networks import init_carry_for, init_params, step_logits
from jaxnav.agents.window import WindowConfig
from jaxnav.errors import ConfigError
from jaxnav.maps.generators import fill_unreachable
from jaxnav.maps.mapio import GridMap
from jaxnav.sim import gymnax_env
from jaxnav.sim import rules as env_rules
from jaxnav.sim.rules import Protocol
from jaxnav.training import ppo

REPO = Path(__file__).resolve().parents[1]
MODEL = ModelConfig()
PROTOCOL = Protocol.strict()


def tiny_grids():
    rng = np.random.default_rng(3)
    return [GridMap("tiny-a", fill_unreachable(rng.random((12, 12)) < 0.2)),
            GridMap("tiny-b", np.zeros((9, 14), bool))]


@pytest.fixture(scope="module")
def data():
    return gymnax_env.build_params(tiny_grids(), goals_per_map=3, starts_per_goal=32, max_length=12.0, seed=1)


def small_settings(**kw):
    base = dict(num_envs=32, num_steps=16, num_updates=2, update_epochs=1, num_minibatches=1, learning_rate=3e-3,
                shaping=1.0, bc_coef=0.5)
    return ppo.PPOSettings(**{**base, **kw})


def fresh(data, s, key=0):
    program = ppo.make_train(MODEL, s, PROTOCOL, data)
    return program, jax.jit(program.init)(jax.random.PRNGKey(key))


SHARED = None  # one settings object for the environment tests, so they share compiled programs


def shared(data):
    global SHARED
    if SHARED is None:
        s = small_settings(num_steps=32, num_minibatches=1, update_epochs=1, bc_coef=0.0, ent_coef=0.0,
                           learning_rate=1e-3)
        SHARED = (s, fresh(data, s)[1])
    return SHARED


@functools.cache
def _rollout_fn(s):
    def fn(data, params, agents, carry, key):
        return ppo.rollout(MODEL, s, PROTOCOL, data, params, agents, carry, key, jnp.float32(1e9),
                           jnp.zeros(agents.slot.shape, bool))
    return jax.jit(fn)


def test_octile_steps():
    d = np.array([0.0, 1.0, np.sqrt(2), 3 + 4 * np.sqrt(2), np.inf])
    assert gymnax_env.octile_steps(d).tolist() == [0, 1, 1, 7, -1]


def test_expert_moves_on_an_open_map_point_at_the_goal(data):
    from jaxnav.moves import DCOL, DROW

    def octile(drow, dcol):
        lo, hi = sorted((abs(drow), abs(dcol)))
        return hi - lo + np.sqrt(2.0) * lo

    pool = data.pool
    open_map = data.bank.index_of("tiny-b")
    rows = np.flatnonzero(np.asarray(pool.map_index) == open_map)[:20]
    for index in rows:
        agent = gymnax_env.start_episode(data, PROTOCOL, gymnax_env.RewardSettings(), jnp.int32(index))
        _, legal = gymnax_env.observe_episode(data, PROTOCOL, agent)
        got = np.asarray(gymnax_env.expert_moves(data, agent, legal))
        pos, goal = np.asarray(agent.env.pos), np.asarray(agent.env.goal)
        d0 = octile(goal[0] - pos[0], goal[1] - pos[1])
        want = np.zeros(8, bool)
        for k in range(8):
            r, c = pos[0] + DROW[k], pos[1] + DCOL[k]
            if 0 <= r < 9 and 0 <= c < 14:  # no walls: optimal = octile distance drops by the step cost
                step = np.hypot(DROW[k], DCOL[k])
                want[k] = abs(octile(goal[0] - r, goal[1] - c) + step - d0) < 1e-6
        np.testing.assert_array_equal(got, want)


def test_curriculum_draws_short_problems_first(data):
    s = small_settings(curriculum_updates=10, curriculum_start=3.0)
    limit0, bc0 = ppo.schedule(s, jnp.int32(0), 12.0)
    limit_end, _ = ppo.schedule(s, jnp.int32(10), 12.0)
    assert float(limit0) == 3.0 and float(limit_end) == s.max_distance and float(bc0) == s.bc_coef
    keys = jax.random.split(jax.random.PRNGKey(0), 200)
    drawn = jax.vmap(gymnax_env.draw_problem, in_axes=(None, 0, None))(data.pool, keys, limit0)
    assert float(np.max(np.asarray(data.pool.distance)[np.asarray(drawn)])) <= 3.0


def test_draw_problem_is_uniform_over_the_allowed_prefix(data):
    distance = np.asarray(data.pool.distance)
    limit = float(distance[4])  # the allowed prefix: problems 0 .. count - 1
    count = int(np.searchsorted(distance, limit, side="right"))
    keys = jax.random.split(jax.random.PRNGKey(1), 4000)
    drawn = np.asarray(jax.vmap(gymnax_env.draw_problem, in_axes=(None, 0, None))(data.pool, keys, limit))
    hist = np.bincount(drawn, minlength=count)
    assert hist.size == count and hist.min() > 0.6 * 4000 / count and hist.max() < 1.4 * 4000 / count
    below = jax.vmap(gymnax_env.draw_problem, in_axes=(None, 0, None))(data.pool, keys[:50], -1.0)
    assert set(np.asarray(below).tolist()) == {0}  # nothing allowed: the shortest problem


def test_gae_matches_numpy():
    rng = np.random.default_rng(0)
    t, n, gamma, lam = 6, 3, 0.9, 0.8
    reward = rng.normal(size=(t, n)).astype(np.float32)
    value = rng.normal(size=(t, n)).astype(np.float32)
    done = np.zeros((t, n), bool)
    done[2, 0] = done[5, 1] = done[0, 2] = done[3, 2] = True
    last = rng.normal(size=n).astype(np.float32)
    adv_ref = np.zeros((t, n))
    for j in range(n):
        running = 0.0
        for i in reversed(range(t)):
            v_next = last[j] if i == t - 1 else value[i + 1, j]
            nonterminal = 0.0 if done[i, j] else 1.0
            delta = reward[i, j] + gamma * v_next * nonterminal - value[i, j]
            running = delta + gamma * lam * nonterminal * running
            adv_ref[i, j] = running
    adv, targets = ppo.gae(jnp.asarray(reward), jnp.asarray(value), jnp.asarray(done), jnp.asarray(last), gamma, lam)
    np.testing.assert_allclose(np.asarray(adv), adv_ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(targets), adv_ref + value, rtol=1e-5, atol=1e-5)


def test_fused_replay_equals_stepping_the_policy():
    key = jax.random.PRNGKey(4)
    actor = init_params(MODEL, key)
    t, n = 7, 5
    obs = jax.random.uniform(key, (t, n, 11), minval=0.0, maxval=9.0)
    reset = jax.random.bernoulli(jax.random.fold_in(key, 1), 0.3, (t, n))
    carry0 = jax.tree_util.tree_map(lambda c: jax.random.normal(jax.random.fold_in(key, 2), (n,) + c.shape),
                                    init_carry_for(MODEL))
    fast = ppo._actor_scan(MODEL, actor, carry0, obs, reset, fused=True)
    slow = ppo._actor_scan(MODEL, actor, carry0, obs, reset, fused=False)
    for a, b in zip(fast, slow):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5)
    # the fused path's hand-written backward (models.lstm_scan) against autodiff of stepping the policy:
    # gradients of the actor and of the start carry, through resets, the logits and the pre-step states
    weights = jax.random.normal(jax.random.fold_in(key, 3), (t, n, 8))

    def loss(actor, carry0, fused):
        logits, h_pre = ppo._actor_scan(MODEL, actor, carry0, obs, reset, fused=fused)
        return jnp.sum(jnp.sin(logits) * weights) + jnp.sum(jnp.square(h_pre))

    fast, slow = (jax.grad(loss, argnums=(0, 1))(actor, carry0, fused) for fused in (True, False))
    for a, b in zip(jax.tree_util.tree_leaves(fast), jax.tree_util.tree_leaves(slow), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-5)
    assert max(float(jnp.max(jnp.abs(x))) for x in jax.tree_util.tree_leaves(fast)) > 0.1


def test_masked_policy_never_picks_an_illegal_move(data):
    s, runner = shared(data)
    _, _, _, traj, _ = _rollout_fn(s)(data, runner.params, runner.agents, runner.carry, jax.random.PRNGKey(5))
    legal = np.asarray(traj.legal)
    action = np.asarray(traj.action)
    picked = np.take_along_axis(legal, action[..., None], axis=-1)[..., 0]
    assert legal.any(axis=-1).all()
    assert picked.all()
    # and the obvious check: a masked distribution puts (numerically) zero mass on illegal moves
    logits = jnp.zeros(8).at[3].set(5.0)
    legal_row = jnp.array([True, False, True, False, False, False, False, True])
    probs = jax.nn.softmax(env_rules.mask_logits(logits, legal_row))
    assert float(probs[~legal_row].sum()) == 0.0


def test_auto_reset_draws_a_new_problem_and_resets_the_carry(data):
    s, runner = shared(data)
    agents, carry, reset, traj, infos = _rollout_fn(s)(data, runner.params, runner.agents, runner.carry,
                                                       jax.random.PRNGKey(7))
    done = np.asarray(infos.done)
    assert done.sum() > 10  # tiny problems, budget 2x A*: episodes end inside 32 steps
    # the step after an episode's end starts with the path-start carry and a fresh step count
    np.testing.assert_array_equal(np.asarray(traj.reset)[1:], done[:-1])
    last_done = done[-1]
    for leaf in jax.tree_util.tree_leaves(carry):
        assert np.all(np.asarray(leaf)[last_done] == 0)
    # one agent by hand: at its budget it is put on a pool problem with steps 0
    agent = gymnax_env.start_episode(data, PROTOCOL, s.rewards, jnp.int32(0))
    agent = agent.replace(env=agent.env.replace(budget=jnp.int32(1)))
    obs, legal = gymnax_env.observe_episode(data, PROTOCOL, agent)
    action = jnp.argmax(legal & (jnp.arange(8) != -1)).astype(jnp.int32)
    new, info = gymnax_env.step_episode(data, PROTOCOL, s.rewards, agent, action, legal, jax.random.PRNGKey(3), 1e9)
    assert bool(info.done) and int(new.env.steps) == 0 and not bool(new.env.done)
    pool = data.pool
    match = (np.asarray(pool.start) == np.asarray(new.env.pos)).all(1) & (np.asarray(pool.goal) == np.asarray(new.env.goal)).all(1)
    assert match.any()


def test_shaping_sums_to_the_potential_difference(data):
    gamma = 0.9
    rewards = gymnax_env.RewardSettings(goal_reward=0.0, step_cost=0.0, shaping=1.0, gamma=gamma)
    rng = np.random.default_rng(2)
    for index in (5, 40, 150):
        agent = gymnax_env.start_episode(data, PROTOCOL, rewards, jnp.int32(index))
        agent = agent.replace(env=agent.env.replace(budget=jnp.int32(10_000)))
        phi0 = -float(gymnax_env.goal_distance(data, agent))
        assert float(agent.phi) == phi0  # the carried potential is the field's value (the pool's start_phi)
        total, t = 0.0, 0
        for _ in range(15):  # a random legal walk (no goal check needed: phi is defined everywhere)
            _, legal = gymnax_env.observe_episode(data, PROTOCOL, agent)
            choices = np.flatnonzero(np.asarray(legal))
            action = jnp.int32(rng.choice(choices))
            new, info = gymnax_env.step_episode(data, PROTOCOL, rewards, agent, action, legal, jax.random.PRNGKey(0), 1e9)
            if bool(info.done):
                phi_t = 0.0  # reached the goal: phi = -0
                total += gamma**t * float(info.reward)
                t += 1
                break
            total += gamma**t * float(info.reward)
            t += 1
            agent = new
            phi_t = -float(gymnax_env.goal_distance(data, agent))
            assert float(agent.phi) == phi_t  # carried, not gathered again
        np.testing.assert_allclose(total, gamma**t * phi_t - phi0, rtol=1e-5, atol=1e-5)


def _fixed_batch(data, s, runner):
    agents, carry, _, traj, _ = _rollout_fn(s)(data, runner.params, runner.agents, runner.carry,
                                               jax.random.PRNGKey(11))
    obs, _ = jax.vmap(functools.partial(gymnax_env.observe_episode, data, PROTOCOL))(agents)
    last = ppo.critic_value(runner.params["critic"], ppo.bootstrap_features(MODEL, carry, obs))
    adv, targets = ppo.gae(traj.reward, traj.value, traj.done, last, s.gamma, s.gae_lambda)
    return runner.carry, traj, adv, targets


def test_one_ppo_update_lowers_the_loss(data):
    s, runner = shared(data)
    carry0, traj, adv, targets = _fixed_batch(data, s, runner)
    batch = ppo.Batch(carry0, traj, adv, targets)
    loss = jax.jit(lambda p: ppo.ppo_loss(MODEL, s, p, batch, 0.0)[0])
    update, optimizer = ppo.make_sharded_update(MODEL, s, 1)
    params, _, _ = update(runner.params, optimizer.init(runner.params), carry0, traj, adv, targets,
                          jax.random.PRNGKey(0))
    before, after = float(loss(runner.params)), float(loss(params))
    assert after < before - 1e-4, (before, after)


@pytest.mark.slow
def test_short_run_improves_success_and_vmaps_over_seeds(data):
    s = small_settings(num_envs=64, num_updates=40, update_epochs=4, num_minibatches=2, learning_rate=1e-2,
                       bc_coef=0.0)
    program = ppo.make_train(MODEL, s, PROTOCOL, data)
    runner, metrics = jax.jit(jax.vmap(program.train))(jax.random.split(jax.random.PRNGKey(0), 2))
    rate = np.asarray(metrics.success_rate)  # f32[2 seeds, 40 updates]
    assert rate.shape == (2, 40)
    first, last = rate[:, :8].mean(), rate[:, -8:].mean()
    assert last > first + 0.1, (first, last)
    a, b = (jax.tree_util.tree_leaves(jax.tree_util.tree_map(lambda x, i=i: x[i], runner.params)) for i in (0, 1))
    assert any(not np.array_equal(x, y) for x, y in zip(a, b))  # the seeds really differ


def _tiny_maps_folder(folder: Path) -> Path:
    from jaxnav.maps.generators import make_scenarios, write_pair

    rng = np.random.default_rng(0)
    for i in range(8):
        blocked = fill_unreachable(rng.random((12, 12)) < 0.15)
        scen = make_scenarios(blocked, f"tiny-{i}", rng, max_bucket=2)
        write_pair(folder, GridMap(f"tiny-{i}", blocked), scen)
    return folder


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "jaxnav.train", *args]  # the train command dispatches `algo: ppo` presets


@pytest.mark.slow
def test_sigkill_and_resume_give_the_same_params(tmp_path):
    maps = _tiny_maps_folder(tmp_path / "maps")
    common = ["--config", str(REPO / "configs/ppo-tiny.yaml"), "--init", "scratch", "--maps", str(maps), "--quiet",
              "--no-eval", "--set", "chunk_updates=1", "--set", "ppo.num_updates=10"]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    whole = subprocess.Popen(_cli(*common, "--out", str(tmp_path / "whole")), env=env, cwd=REPO)
    killed = subprocess.Popen(_cli(*common, "--out", str(tmp_path / "killed")), env=env, cwd=REPO,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while not (tmp_path / "killed/checkpoints/3").is_dir():
        assert killed.poll() is None and time.time() < deadline
        time.sleep(0.05)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    assert not (tmp_path / "killed/summary.json").exists()
    assert whole.wait(timeout=240) == 0
    resumed = subprocess.run(_cli(*common, "--out", str(tmp_path / "killed"), "--resume"), env=env, cwd=REPO,
                             capture_output=True, text=True, timeout=240)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "resuming" in resumed.stderr
    a = (tmp_path / "whole/models/lstm.msgpack").read_bytes()
    b = (tmp_path / "killed/models/lstm.msgpack").read_bytes()
    assert a == b
    # the run folder loads like a supervised one
    from jaxnav.training.runs import load_run

    run = load_run(tmp_path / "whole")
    assert list(run.agents) == ["lstm"]
    lines = (tmp_path / "killed/metrics.jsonl").read_text().splitlines()
    assert len(lines) == 10


DEVICES_SCRIPT = textwrap.dedent("""
    import jax, jax.numpy as jnp, numpy as np
    assert len(jax.devices()) == 2
    import tests.test_ppo as t
    data = t.gymnax_env.build_params(t.tiny_grids(), goals_per_map=3, starts_per_goal=32, max_length=12.0, seed=1)
    s = t.small_settings(num_envs=32, update_epochs=2, num_minibatches=1)
    _, runner = t.fresh(data, s)
    carry0, traj, adv, targets = t._fixed_batch(data, s, runner)
    out = []
    for k in (1, 2):
        update, optimizer = t.ppo.make_sharded_update(t.MODEL, s, k)
        params, _, losses = update(runner.params, optimizer.init(runner.params), carry0, traj, adv, targets,
                                   jax.random.PRNGKey(0))
        out.append((params, losses))
    for a, b in zip(jax.tree_util.tree_leaves(out[0]), jax.tree_util.tree_leaves(out[1])):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-4, atol=2e-5)
    moved = max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree_util.tree_leaves(out[0][0]),
                                                               jax.tree_util.tree_leaves(runner.params)))
    assert moved > 1e-4
    print("OK")
""")


@pytest.mark.slow
def test_two_devices_give_the_same_update_as_one():
    from conftest import xla_env

    env = xla_env({**os.environ, "PYTHONPATH": str(REPO)}, devices=2)
    res = subprocess.run([sys.executable, "-c", DEVICES_SCRIPT], env=env, cwd=REPO, capture_output=True, text=True,
                         timeout=240)
    assert res.returncode == 0 and "OK" in res.stdout, res.stderr[-3000:]


def test_train_dispatches_ppo_presets_and_rejects_bad_keys(tmp_path):
    from jaxnav.training import config as config_lib
    from jaxnav.training import presets

    def kind(source):
        return presets.kind_of(presets.read_preset(source)[0])

    assert kind(REPO / "configs/ppo-tiny.yaml") == "ppo"  # an old path: the preset of that name
    assert kind("ppo") == kind(REPO / "configs/ppo/ppo.yaml") == kind("best-ppo") == "ppo"  # best-ppo: base: ppo
    assert kind(REPO / "configs/tiny.yaml") == "supervised"
    cfg = config_lib.resolve_ppo(REPO / "configs/ppo-tiny.yaml", ["ppo.num_updates=3"])
    assert cfg.ppo.num_updates == 3 and cfg.ppo.num_envs == 64
    with pytest.raises(ConfigError, match="ppo.no_such_key"):
        config_lib.resolve_ppo(REPO / "configs/ppo-tiny.yaml", ["ppo.no_such_key=1"])
    with pytest.raises(ConfigError, match="num_minibatches"):
        config_lib.resolve_ppo(None, ["ppo.num_envs=30", "ppo.num_minibatches=4"])
    with pytest.raises(ConfigError, match=r"^ppo\.learning_rate = 'abc': expected a number$"):
        config_lib.resolve_ppo(None, ["ppo.learning_rate=abc"])


def test_speed_settings_keep_the_numbers_and_extra_inputs_reach_the_critic():
    key = jax.random.PRNGKey(8)
    t, n = 9, 4
    obs = jax.random.uniform(key, (t, n, 11), minval=0.0, maxval=9.0)
    reset = jax.random.bernoulli(jax.random.fold_in(key, 1), 0.3, (t, n))
    for model in (MODEL, ModelConfig(extra_inputs=("goal-sincos", "goal-rel-prev", "distance-bounded"))):
        params = {"actor": init_params(model, key),
                  "critic": ppo.init_critic(jax.random.fold_in(key, 3), ppo.critic_inputs(model), 16)}
        carry0 = ppo.batch_carry(model, n)
        logits, value = ppo.sequence_outputs(model, params, carry0, obs, reset)
        assert logits.shape == (t, n, 8) and value.shape == (t, n)
        logits_u, value_u = ppo.sequence_outputs(model, params, carry0, obs, reset, unroll=4)  # unrolled scan
        np.testing.assert_allclose(np.asarray(logits_u), np.asarray(logits), rtol=1e-6, atol=1e-6)
        _, value_bf16 = ppo.sequence_outputs(model, params, carry0, obs, reset, critic_dtype="bfloat16")
        assert value_bf16.dtype == jnp.float32
        np.testing.assert_allclose(np.asarray(value_bf16), np.asarray(value), rtol=0.05, atol=0.05)
    assert ppo.critic_inputs(model) == 11 + 5 + 12 and ppo.critic_inputs(MODEL) == 23
    with pytest.raises(Exception, match="critic_dtype"):
        small_settings(critic_dtype="float16").validate()


def test_revisit_penalty_charges_a_return_to_a_recent_cell(data):
    rewards = gymnax_env.RewardSettings(goal_reward=0.0, step_cost=0.0, shaping=0.0, revisit_penalty=0.5,
                                    revisit_window=4)
    pool = data.pool
    col = np.asarray(pool.start)[:, 1]
    ok = (np.asarray(pool.map_index) == data.bank.index_of("tiny-b")) & (np.asarray(pool.distance) > 4)
    index = int(np.flatnonzero(ok & (col >= 2) & (col <= 12))[0])  # open map: E and W legal throughout
    agent = gymnax_env.start_episode(data, PROTOCOL, rewards, jnp.int32(index))
    agent = agent.replace(env=agent.env.replace(budget=jnp.int32(100)))
    got = []
    for action in (0, 4, 4, 0):  # E, W (back to the start), W (new), E (back to the start)
        _, legal = gymnax_env.observe_episode(data, PROTOCOL, agent)
        agent, info = gymnax_env.step_episode(data, PROTOCOL, rewards, agent, jnp.int32(action), legal,
                                        jax.random.PRNGKey(0), 1e9)
        got.append(float(info.reward))
    assert got == [0.0, -0.5, 0.0, -0.5]


@pytest.mark.parametrize("model", [
    ModelConfig(kind="gru", hidden=6),
    ModelConfig(kind="memory-lstm", hidden=6, extra_inputs=("goal-sincos",)),
    ModelConfig(kind="planner-lstm", hidden=6, field_prior=4.0, window=WindowConfig(size=16, sweeps=2)),
], ids=lambda m: m.kind)
def test_ppo_takes_the_other_recurrent_kinds(data, model):
    """The GRU, the memory agent and the planner go through PPO: the critic reads the last layer's hidden state (not
    a row of it), the memory grids (the windows) are put back at episode starts, and two updates run and change the
    actor."""
    n = 5
    carry = jax.tree_util.tree_map(lambda c: c + 1, ppo.batch_carry(model, n))
    net = carry[1] if has_memory(model) else carry
    hidden = net[-1][1] if isinstance(net[-1], tuple) else net[-1]
    np.testing.assert_array_equal(np.asarray(ppo._hidden(model, carry, jnp.zeros((n, 11)))), np.asarray(hidden))
    reset = jnp.array([True, False, True, False, False])
    back = ppo._reset_carry(model, carry, reset)
    for c0, c, b in zip(*(jax.tree_util.tree_leaves(t) for t in (ppo.batch_carry(model, n), carry, back))):
        np.testing.assert_array_equal(np.asarray(b)[np.asarray(reset)], np.asarray(c0)[np.asarray(reset)])
        np.testing.assert_array_equal(np.asarray(b)[~np.asarray(reset)], np.asarray(c)[~np.asarray(reset)])
    s = small_settings(num_envs=16, num_steps=8, num_updates=2, bc_coef=0.0)
    program = ppo.make_train(model, s, PROTOCOL, data)
    runner = jax.jit(program.init)(jax.random.PRNGKey(0))
    after, metrics = jax.jit(functools.partial(ppo.run_updates, program, n=2))(runner)
    assert np.isfinite(np.asarray(metrics.loss)).all() and np.asarray(metrics.loss).shape == (2,)
    assert any(not np.array_equal(x, y) for x, y in zip(jax.tree_util.tree_leaves(runner.params["actor"]),
                                                        jax.tree_util.tree_leaves(after.params["actor"])))


@pytest.mark.parametrize("field, value", [("ent_coef", -0.01), ("bc_updates", -3), ("clip_eps", 0.0)])
def test_settings_name_a_value_out_of_range(field, value):
    """A loss weight of the wrong sign would train silently towards the wrong goal: one-line error."""
    from jaxnav.errors import ConfigError

    with pytest.raises(ConfigError, match=rf"^ppo\.{field} = .*: out of range$"):
        small_settings(**{field: value}).validate()
    with pytest.raises(ConfigError, match=r"^ppo\.num_envs = 30: must split evenly into num_devices x num_minibatches"):
        small_settings(num_envs=30, num_minibatches=4).validate()


def test_num_devices_zero_takes_the_most_local_devices_that_split_the_envs(monkeypatch):
    monkeypatch.setattr(ppo.jax, "local_devices", lambda: [object()] * 6)
    assert ppo.device_count(small_settings(num_envs=64, num_minibatches=2, num_devices=0)) == 4  # 64 / (d x 2)
    assert ppo.device_count(small_settings(num_envs=96, num_minibatches=2, num_devices=0)) == 6
    assert ppo.device_count(small_settings(num_envs=64, num_minibatches=2, num_devices=3)) == 3  # as set
    with pytest.raises(ConfigError, match="num_devices"):
        small_settings(num_devices=-1).validate()


def test_a_checkpoint_of_an_earlier_runner_format_is_a_one_line_error():
    from jaxnav.errors import ConfigError
    from jaxnav.training import ppo_adapter

    ppo_adapter.check_runner_format({"update": 3, "runner_format": ppo_adapter.RUNNER_FORMAT}, "RUN/checkpoints/3")
    with pytest.raises(ConfigError, match=r"RUN/checkpoints/3: a PPO checkpoint of runner format 1 ") as err:
        ppo_adapter.check_runner_format({"update": 3}, "RUN/checkpoints/3")  # written before the format was kept
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("model", [
    ModelConfig(kind="planner-lstm", hidden=5, field_prior=4.0, window=WindowConfig(size=16, sweeps=2)),
    ModelConfig(kind="planner-gru", hidden=4, window=WindowConfig(size=16, sweeps=2)),
    ModelConfig(kind="memory-lstm", hidden=4),
], ids=lambda m: m.kind)
def test_replay_of_a_carried_state_kind_equals_its_rollout_and_the_policy(data, model):
    """The rollout stores the window's (the memory's) features beside the observation; the replay reads them (fused
    for the planner LSTM) and gives the rollout's own log-probabilities, and stepping the deployed policy
    (:func:`jaxnav.agents.networks.step_logits`, which senses the raw observation itself) along the same steps gives
    the same logits: the stored features are the policy's."""
    s = small_settings(num_envs=8, num_steps=24, bc_coef=0.0)
    program = ppo.make_train(model, s, PROTOCOL, data)
    runner = jax.jit(program.init)(jax.random.PRNGKey(1))
    roll = jax.jit(lambda r: ppo.rollout(model, s, PROTOCOL, data, r.params, r.agents, r.carry, jax.random.PRNGKey(2),
                                         jnp.float32(1e9), jnp.zeros(r.agents.slot.shape, bool)))
    _, _, _, traj, infos = roll(runner)
    assert traj.obs.shape == (24, 8, 11 + feature_size(model)) and np.asarray(infos.done).sum() > 0
    logits, _ = jax.jit(lambda p: ppo.sequence_outputs(model, p, runner.carry, traj.obs, traj.reset))(runner.params)
    logp = jnp.take_along_axis(jax.nn.log_softmax(env_rules.mask_logits(logits, traj.legal)), traj.action[..., None],
                               axis=-1)[..., 0]
    np.testing.assert_allclose(np.asarray(logp), np.asarray(traj.logp), rtol=1e-5, atol=1e-5)
    slow, _ = ppo._actor_scan(model, runner.params["actor"], runner.carry, traj.obs, traj.reset, fused=False)
    np.testing.assert_allclose(np.asarray(slow), np.asarray(logits), rtol=1e-5, atol=1e-5)
    step = jax.jit(jax.vmap(functools.partial(step_logits, model, runner.params["actor"])))
    carry, want = runner.carry, []
    for t in range(traj.obs.shape[0]):
        carry = ppo._reset_carry(model, carry, traj.reset[t])
        carry, out = step(carry, traj.obs[t, :, :11])
        want.append(out)
    np.testing.assert_allclose(np.stack(want), np.asarray(logits), rtol=1e-5, atol=1e-5)

