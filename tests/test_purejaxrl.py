"""jaxnav.make() is a drop-in gymnax environment: a PureJaxRL-shaped recurrent PPO (tests/purejaxrl_ppo.py, written
against gymnax only, wrapped in gymnax's own FlattenObservationWrapper and LogWrapper) runs on it and on gymnax's
CartPole-v1 with nothing changed but the line that makes the env, and its logged returns rise on a small map."""

from __future__ import annotations

import inspect
import pickle
import sys

import chex
import gymnax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnax.environments import spaces as gymnax_spaces
from gymnax.wrappers.purerl import FlattenObservationWrapper, LogWrapper, StickyActionWrapper
from purejaxrl_ppo import make_train, mean_returns

import jaxnav
from jaxnav.sim import spaces

# the XLA compile of the whole train program (~20-40 s on a busy 2-core CPU at the default level) dominates these
# tests; level 0 halves it and the runs are short anyway. The numbers below were measured with it.
FAST_COMPILE = {"xla_backend_optimization_level": 0}


def walls() -> np.ndarray:
    """bool[16, 16] (True = blocked): three walls that make detours."""
    blocked = np.zeros((16, 16), bool)
    blocked[4, 2:12] = blocked[10, 5:16] = blocked[6:10, 8] = True
    return blocked


def make_small_env():
    """The one line that differs from PureJaxRL's ``gymnax.make("CartPole-v1")``."""
    return jaxnav.make(maps=[walls()], goals_per_map=4, starts_per_goal=32, max_length=16.0)


def test_the_loop_names_no_environment():
    source = inspect.getsource(make_train)
    assert "jaxnav" not in source and "make_env()" in source and "LogWrapper(FlattenObservationWrapper(env))" in source


def test_ppo_loop_runs_on_gymnax_cartpole():
    """The same loop on a gymnax built-in (so it is gymnax-shaped, not fitted to jaxnav): CartPole pays 1 per step,
    so the LogWrapper's return of every finished episode equals its length."""
    config = {"NUM_ENVS": 4, "NUM_STEPS": 16, "TOTAL_TIMESTEPS": 4 * 16 * 2, "HIDDEN": 16}
    train = jax.jit(make_train(config, lambda: gymnax.make("CartPole-v1")), compiler_options=FAST_COMPILE)
    metric = train(jax.random.PRNGKey(0))["metric"]
    ended = np.asarray(metric["returned_episode"])
    assert ended.shape == (2, 16, 4) and ended.sum() >= 2  # random CartPole episodes last ~20 steps
    lengths = np.asarray(metric["returned_episode_lengths"])[ended]
    np.testing.assert_array_equal(np.asarray(metric["returned_episode_returns"])[ended], lengths.astype(np.float32))
    assert (lengths >= 8).all()  # CartPole cannot fall in fewer than 8 steps


def test_ppo_logged_returns_rise_on_jaxnav():
    """16 envs x 32 steps x 48 updates (24.6k steps), seed 0. Measured (mean logged return of the episodes that ended
    in the first 6 updates / last 6 updates): -0.117 / 0.658 (success 0.03 -> 0.31); a random walk scores about
    -0.1. Asserted: a rise of more than 0.35, under half the measured 0.78."""
    config = {"NUM_ENVS": 16, "NUM_STEPS": 32, "TOTAL_TIMESTEPS": 16 * 32 * 48, "LR": 1e-3, "HIDDEN": 64}
    train = jax.jit(make_train(config, make_small_env), compiler_options=FAST_COMPILE)
    metric = train(jax.random.PRNGKey(0))["metric"]
    returns = mean_returns(metric)
    ended, success = np.asarray(metric["returned_episode"]), np.asarray(metric["success"])
    first, last = np.nanmean(returns[:6]), np.nanmean(returns[-6:])
    print(f"logged mean episode return: first 6 updates {first:.3f}, last 6 updates {last:.3f}; success "
          f"{success[:6][ended[:6]].mean():.2f} -> {success[-6:][ended[-6:]].mean():.2f}")
    assert returns.shape == (48,) and np.isfinite(returns).all()  # episodes end in every update
    assert last - first > 0.35 and last > 0.0


@pytest.fixture(scope="module")
def small_env():
    return jaxnav.make(maps=[walls()], goals_per_map=2, starts_per_goal=16, max_length=6.0)


def test_batched_step_compiles_once(small_env):
    env, params = small_env
    chex.clear_trace_counter()
    step = jax.jit(jax.vmap(chex.assert_max_traces(env.step, n=1), in_axes=(0, 0, 0, None)),
                   compiler_options=FAST_COMPILE)
    n = 8
    _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(1), n), params)
    for i, p in enumerate([params, params, params.replace(max_distance=jnp.float32(3.0))]):
        keys = jax.random.split(jax.random.PRNGKey(10 + i), n)
        actions = jax.random.randint(jax.random.PRNGKey(20 + i), (n,), 0, env.num_actions)
        obs, state, reward, terminated, truncated, info = step(keys, state, actions, p)
    assert obs.shape == (n, 11) and info["action_mask"].shape == (n, 8) and reward.dtype == jnp.float32


def test_logwrapper_lengths_are_the_env_steps(small_env):
    """Random moves on short problems: where an episode ended, LogWrapper's length and return are the env's own
    ``info["steps"]`` and ``info["episode_return"]``; both ways of ending occur."""
    env, params = small_env
    log_env, n, t = LogWrapper(env), 16, 48

    def run(key):
        key_reset, key_run = jax.random.split(key)
        _, state = jax.vmap(log_env.reset, in_axes=(0, None))(jax.random.split(key_reset, n), params)

        def one(state, key):
            key_act, key_step = jax.random.split(key)
            action = jax.random.randint(key_act, (n,), 0, log_env.num_actions)
            _, state, _, terminated, truncated, info = jax.vmap(log_env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(key_step, n), state, action, params)
            return state, (terminated, truncated, info)

        return jax.lax.scan(one, state, jax.random.split(key_run, t))[1]

    terminated, truncated, info = jax.jit(run, compiler_options=FAST_COMPILE)(jax.random.PRNGKey(3))
    ended = np.asarray(info["returned_episode"])
    assert np.array_equal(ended, np.asarray(terminated | truncated))
    assert np.asarray(terminated)[ended].any() and np.asarray(truncated)[ended].any()
    np.testing.assert_array_equal(np.asarray(info["returned_episode_lengths"])[ended], np.asarray(info["steps"])[ended])
    np.testing.assert_allclose(np.asarray(info["returned_episode_returns"])[ended],
                               np.asarray(info["episode_return"])[ended], rtol=1e-5, atol=1e-5)
    budget = np.asarray(info["budget"])[ended & np.asarray(truncated)]
    np.testing.assert_array_equal(np.asarray(info["steps"])[ended & np.asarray(truncated)], budget)


def test_spaces_pass_gymnax_isinstance_checks(small_env, monkeypatch):
    """gymnax's Flatten and StickyAction wrappers check isinstance(space, gymnax Box / Discrete): with gymnax
    imported jaxnav's spaces are also gymnax's; without it they are jaxnav's classes alone."""
    env, params = small_env
    assert isinstance(env.action_space(params), gymnax_spaces.Discrete)
    assert isinstance(env.observation_space(params), gymnax_spaces.Box)
    assert isinstance(jaxnav.make(maps=[walls()], goals_per_map=1, starts_per_goal=2, max_length=6.0,
                                  mask_in_obs=True)[0].observation_space(params), gymnax_spaces.Dict)
    assert FlattenObservationWrapper(env).observation_space(params).shape == (11,)
    sticky = StickyActionWrapper(env, sticky_action_prob=0.5)
    _, state = sticky.reset(jax.random.PRNGKey(0), params)
    assert sticky.step(jax.random.PRNGKey(1), state, 3, params)[0].shape == (11,)
    box = env.observation_space(params)
    again = pickle.loads(pickle.dumps(box))
    assert isinstance(again, gymnax_spaces.Box) and again.shape == (11,) and np.array_equal(again.high, box.high)
    assert type(env.action_space(params)) is not spaces.Discrete
    monkeypatch.delitem(sys.modules, "gymnax.environments.spaces")
    assert type(env.action_space(params)) is spaces.Discrete and type(spaces.Box(0, 1, (2,))) is spaces.Box
