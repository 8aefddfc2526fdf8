"""benchmarks/env.py on a tiny map: the random actions, the scanned env program against a Python loop of
jitted steps, and the command end to end (no timing asserted)."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import benchmark_module

import jaxnav
from jaxnav.sim.rules import Protocol


@pytest.fixture(scope="module")
def bench():
    """benchmarks/env.py as a module (its folder on sys.path, as when it runs as a script)."""
    with benchmark_module("env.py") as module:
        yield module


def test_random_action_rules(bench):
    keys = jax.random.bits(jax.random.PRNGKey(3), (400,), jnp.uint32)  # 32 random bits an action
    only_five = jnp.zeros(8, bool).at[5].set(True)
    legal = jax.vmap(bench.random_action, in_axes=(0, None, None))(keys, only_five, "legal")
    assert set(np.asarray(legal).tolist()) == {5}
    two = jnp.zeros(8, bool).at[jnp.array([1, 6])].set(True)
    picked = np.asarray(jax.vmap(bench.random_action, in_axes=(0, None, None))(keys, two, "legal"))
    assert set(picked.tolist()) == {1, 6} and 120 < (picked == 1).sum() < 280
    none = bench.random_action(keys[0], jnp.zeros(8, bool), "legal")
    assert int(none) == 0
    every = np.asarray(jax.vmap(bench.random_action, in_axes=(0, None, None))(keys, only_five, "all"))
    assert set(every.tolist()) == set(range(8))
    three = jnp.zeros(8, bool).at[jnp.array([0, 3, 7])].set(True)
    counts = np.bincount(np.asarray(jax.vmap(bench.random_action, in_axes=(0, None, None))(keys, three, "legal")),
                         minlength=8)
    assert counts[[1, 2, 4, 5, 6]].sum() == 0 and all(90 < c < 180 for c in counts[[0, 3, 7]])


@pytest.mark.parametrize("rule", ["legal", "all"])
def test_env_program_equals_a_python_loop_of_steps(bench, tiny_maze, rule):
    protocol = Protocol.strict(budget_steps=3)  # episodes end inside the run: the auto-reset is exercised
    env, params = jaxnav.make(maps=[tiny_maze], protocol=protocol, goals_per_map=2, starts_per_goal=4, max_length=6)
    n, steps = 4, 7
    compiled, args, _ = bench.lower_env(env, params, n, steps, rule, seed=1, chunk=2)  # two chunks of two
    state, mask, totals = compiled(*args)

    keys, ref_state, ref_mask = bench.initial_envs(env, params, n, seed=1)
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    reward, episodes = np.zeros(n, np.float32), np.zeros(n, np.int64)
    for t in range(steps):
        action_key, step_key = jax.vmap(bench.step_keys, in_axes=(0, None))(keys, jnp.int32(t))
        action = jax.vmap(bench.random_action, in_axes=(0, 0, None))(action_key, ref_mask, rule)
        _, ref_state, r, terminated, truncated, info = step(step_key, ref_state, action, params)
        ref_mask = info["action_mask"]
        reward += np.asarray(r)
        episodes += np.asarray(terminated | truncated)
    np.testing.assert_array_equal(np.asarray(state.env.pos), np.asarray(ref_state.env.pos))
    np.testing.assert_array_equal(np.asarray(state.env.steps), np.asarray(ref_state.env.steps))
    np.testing.assert_array_equal(np.asarray(mask), np.asarray(ref_mask))
    np.testing.assert_allclose(np.asarray(totals.reward), reward, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(totals.episodes), episodes)
    assert episodes.min() >= 2  # budget 3 over 7 steps: every env was reset at least twice
    assert np.isfinite(np.asarray(totals.checksum)).all()


def test_command_end_to_end(bench, tiny_maze, tmp_path, capsys):
    rows = ["".join("@" if b else "." for b in row) for row in tiny_maze]
    (tmp_path / "tiny.map").write_text("type octile\nheight 5\nwidth 5\nmap\n" + "\n".join(rows) + "\n")
    problems = [(0, 0, 4, 0, 4.0), (0, 0, 0, 4, 4.0), (4, 0, 0, 0, 4.0), (2, 2, 4, 4, 4.0)]  # x, y, gx, gy
    lines = [f"0\ttiny.map\t5\t5\t{x}\t{y}\t{gx}\t{gy}\t{d}" for x, y, gx, gy, d in problems]
    (tmp_path / "tiny.map.scen").write_text("version 1\n" + "\n".join(lines) + "\n")
    code = bench.main(["--folder", str(tmp_path), "--envs", "4", "--steps", "4", "--repeats", "1",
                       "--actions", "legal", "--goals-per-map", "1", "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [r["name"] for r in result["rows"]] == ["env, legal actions", "rollout, paper LSTM, random weights",
                                                    "rollout, random logits"]
    env_row = result["rows"][0]
    assert env_row["work"] == 16 and env_row["checksum_finite"] and len(env_row["times"]) == 1
    assert set(result["ratios"]) == {"env, legal actions / rollout, paper LSTM, random weights",
                                     "env, legal actions / rollout, random logits"}
    assert all(r["of_medians"] > 0 and r["median_paired"] > 0 for r in result["ratios"].values())


def test_rebuilt_step_equals_env_step_and_an_ablation_differs(bench, tiny_maze):
    env, params = jaxnav.make(maps=[tiny_maze], protocol=Protocol.strict(budget_steps=3), goals_per_map=2,
                              starts_per_goal=4, max_length=6)
    outs = {}
    for name, flags in (("env.step", None), ("rebuilt", {}), ("fixed reset", {"draw": "fixed"})):
        step_fn = None if flags is None else bench.ablated_step(env, flags)
        compiled, args, _ = bench.lower_env(env, params, 4, 5, "legal", seed=2, step_fn=step_fn)
        outs[name] = compiled(*args)
    assert bench.same_run(outs["rebuilt"], outs["env.step"])
    assert not bench.same_run(outs["fixed reset"], outs["env.step"])  # the checksum sees the new episodes
