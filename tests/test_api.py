"""The front door (``import jaxnav``): the gymnax-style environment, problems on a NumPy map, rollouts of agents
and planners, load_agent, and the errors on bad input. Hand-made maps with known answers; the rollout against the
one-at-a-time NumPy reference."""

from __future__ import annotations

import json
import re

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.agents.config import ModelConfig
from jaxnav.agents.networks import init_params, make_policy
from jaxnav.errors import ConfigError, InputError, JaxnavError
from jaxnav.moves import DCOL, DROW, NUM_MOVES
from jaxnav.planning.optimal import distance_field
from jaxnav.sim.policy import Policy
from jaxnav.testing.networks import numpy_policy
from jaxnav.testing.rollout import rollout_reference

E, SE, S, SW, W, NW, N, NE = range(8)


def corridor() -> np.ndarray:
    """bool[5, 7]: an open 3x5 room inside walls; (2, 1) .. (2, 5) is its middle row."""
    blocked = np.ones((5, 7), bool)
    blocked[1:4, 1:6] = False
    return blocked


def wall_map() -> np.ndarray:
    grid = np.zeros((24, 24), bool)
    grid[4:20, 12] = True
    return grid


@pytest.fixture(scope="module")
def small_env():
    return jaxnav.make(maps=[wall_map()], goals_per_map=3, starts_per_goal=16, max_length=20.0, seed=3)


def state_at(env, params, start, goal, astar_steps):
    """A state of ``env`` on the problem (start, goal) (built like reset builds one)."""
    from jaxnav.sim.gymnax_env import goal_distance, start_episode

    rows = jnp.asarray([[0, *start, *goal, astar_steps, 0] + [0] * 13], jnp.int32)  # the rest: filled in below
    pool = params.pool.replace(rows=rows, distance=jnp.zeros(1, jnp.float32))
    from jaxnav.sim.rules import legal_moves, observe_state

    state = start_episode(params.replace(pool=pool), env.protocol, env.rewards, jnp.int32(0))
    # the potential, the legal moves and the observation of the start, as the pool's row would hold them
    return state.replace(phi=-goal_distance(params, state), legal=legal_moves(params.bank, state.env, env.protocol),
                         obs=observe_state(params.bank, state.env, env.protocol.range_cap))


def test_front_door_names():
    for name in ("make", "load_agent", "problems", "rollout", "plot_paths", "Protocol", "Agent", "agent_names"):
        assert name in dir(jaxnav) and getattr(jaxnav, name) is not None
    with pytest.raises(AttributeError):
        jaxnav.no_such_name  # noqa: B018


def test_gymnax_interface(small_env):
    env, params = small_env
    assert env.num_actions == 8 and env.action_space(params).n == 8
    assert env.observation_space(params).shape == (11,) and env.name == "jaxnav-strict"
    assert env.default_params is params
    obs, state = env.reset(jax.random.key(0), params)
    assert obs.shape == (11,) and obs.dtype == jnp.float32
    assert bool(env.observation_space(params).contains(obs))
    again, same = env.reset(jax.random.key(0), params)
    np.testing.assert_array_equal(obs, again)
    starts = {tuple(np.asarray(env.reset(jax.random.key(k), params)[1].env.pos)) for k in range(12)}
    assert len(starts) > 3  # reset draws from its key
    obs, state, reward, terminated, truncated, info = env.step(jax.random.key(1), state, 0, params)
    assert reward.dtype == jnp.float32 and terminated.dtype == bool and truncated.dtype == bool
    for key in ("action_mask", "final_observation", "success", "steps", "terminated", "truncated"):
        assert key in info
    np.testing.assert_array_equal(info["action_mask"], np.asarray(obs[:8]) > 0)  # strict: range > 0 is legal
    assert 0 <= int(env.action_space(params).sample(jax.random.key(2))) < 8


def test_step_rules_reward_and_auto_reset():
    # one goal, every start one straight step from it
    env, params = jaxnav.make(maps=[wall_map()], goals_per_map=1, starts_per_goal=8, max_length=1.0, seed=1)
    _, state = env.reset(jax.random.key(0), params)
    drow, dcol = (np.asarray(state.env.goal) - np.asarray(state.env.pos)).tolist()
    action = next(k for k in range(8) if (DROW[k], DCOL[k]) == (drow, dcol))
    _, before = env.reset(jax.random.key(5), params)
    obs, new, reward, terminated, truncated, info = env.step(jax.random.key(5), state, jnp.int32(action), params)
    assert bool(terminated) and not bool(truncated) and bool(info["success"]) and int(info["steps"]) == 1
    # goal reward - step cost + shaping * (phi' - phi), phi = -distance: 1 - 0.01 + 0.1 * (0 - (-1))
    assert float(reward) == pytest.approx(1.0 - 0.01 + 0.1 * 1.0)
    final = np.asarray(info["final_observation"])
    assert final[9] == 0.0 and final[10] == action  # at the goal, the previous move the one taken
    # auto-reset with the same key as reset(key): the same new problem, its first observation
    np.testing.assert_array_equal(np.asarray(new.env.pos), np.asarray(before.env.pos))
    np.testing.assert_array_equal(obs, env.reset(jax.random.key(5), params)[0])
    assert int(new.env.steps) == 0 and float(new.ret) == 0.0
    # a step away from the goal: -step cost + 0.1 * (phi' - phi) = -0.01 - 0.1 * (distance gained)
    field = distance_field(wall_map(), tuple(np.asarray(state.env.goal)))
    away = (action + 4) % 8
    pos = np.asarray(state.env.pos)
    _, _, reward, terminated, _, _ = env.step(jax.random.key(5), state, jnp.int32(away), params)
    gained = field[pos[0] + DROW[away], pos[1] + DCOL[away]] - field[pos[0], pos[1]]
    assert not bool(terminated) and float(reward) == pytest.approx(-0.01 - 0.1 * gained, abs=1e-6)


def test_illegal_move_stays_under_strict_and_collides_under_the_paper_rules():
    grid = corridor()
    env, params = jaxnav.make(maps=[grid], goals_per_map=1, starts_per_goal=4)
    state = state_at(env, params, (1, 1), (3, 5), 10)
    _, new, reward, terminated, truncated, info = env.step(jax.random.key(0), state, jnp.int32(N), params)
    assert np.asarray(new.env.pos).tolist() == [1, 1] and int(new.env.steps) == 1
    assert not bool(terminated) and not bool(truncated) and float(reward) == pytest.approx(-0.01)
    paper, pparams = jaxnav.make(maps=[grid], protocol="paper", goals_per_map=1, starts_per_goal=4)
    state = state_at(paper, pparams, (1, 1), (3, 5), 10)
    _, _, _, terminated, truncated, info = paper.step(jax.random.key(0), state, jnp.int32(N), pparams)
    assert bool(terminated) and bool(info["collision"]) and not bool(info["success"]) and not bool(truncated)


def test_budget_truncates():
    env, params = jaxnav.make(maps=[corridor()], protocol=jaxnav.Protocol.strict(budget_steps=2), goals_per_map=1,
                              starts_per_goal=4)
    state = state_at(env, params, (2, 1), (2, 5), 4)
    outs = []
    for t in range(2):
        obs, state, reward, terminated, truncated, info = env.step(jax.random.key(t), state, jnp.int32(W), params)
        outs.append((bool(terminated), bool(truncated), int(info["steps"])))
    assert outs == [(False, False, 1), (False, True, 2)]  # W from (2, 1) is a wall: stays, then the budget


def test_bad_actions_and_keys_are_one_line_errors(small_env):
    env, params = small_env
    _, state = env.reset(jax.random.key(0), params)
    for bad, words in [(0.5, "integer move"), (jnp.zeros(8), "integer move"), (jnp.zeros(2, jnp.int32), "shape"),
                       (9, "not a move"), (True, "integer move")]:
        with pytest.raises(InputError, match=words) as err:
            env.step(jax.random.key(1), state, bad, params)
        assert "\n" not in str(err.value)
    with pytest.raises(InputError, match="integer move"):  # at trace time too
        jax.jit(env.step)(jax.random.key(1), state, jnp.float32(1), params)
    with pytest.raises(InputError, match="jax.random key"):
        env.reset(0, params)
    with pytest.raises(InputError, match="jax.random key"):
        env.step(jnp.zeros(3, jnp.uint32), state, 0, params)
    # a traced out-of-range move is an illegal move: the agent stays
    _, new, *_ = jax.jit(env.step)(jax.random.key(1), state, jnp.int32(12), params)
    assert np.asarray(new.env.pos).tolist() == np.asarray(state.env.pos).tolist()


def test_traced_out_of_range_moves_are_flagged_in_info():
    """A traced move outside 0..7 (plain jnp.int32, jit, vmap, scan) stays and counts the step, as an illegal move
    does, and says so: ``info["invalid_action"]`` is True for it and False for every move 0..7."""
    env, params = jaxnav.make(maps=[corridor()], goals_per_map=1, starts_per_goal=4)
    state = state_at(env, params, (2, 3), (2, 5), 10)  # the middle of the room: every move is legal
    key = jax.random.key(0)
    for action in (8, -1, 100):
        for step in (env.step, jax.jit(env.step)):
            _, new, reward, terminated, truncated, info = step(key, state, jnp.int32(action), params)
            assert bool(info["invalid_action"]), (action, step)
            assert np.asarray(new.env.pos).tolist() == [2, 3] and int(new.env.steps) == 1
            assert not bool(terminated) and not bool(truncated) and float(reward) == pytest.approx(-0.01)
    for action in range(8):
        assert not bool(env.step(key, state, jnp.int32(action), params)[5]["invalid_action"])
    actions = jnp.array([0, 8, 3, -2, 7, 9], jnp.int32)
    batch = jax.tree_util.tree_map(lambda x: jnp.stack([x] * len(actions)), state)
    keys = jax.random.split(key, len(actions))
    info = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))(keys, batch, actions, params)[5]
    assert info["invalid_action"].tolist() == [False, True, False, True, False, True]

    def one(state, action):
        _, state, _, _, _, info = env.step(key, state, action, params)
        return state, info["invalid_action"]

    _, flags = jax.lax.scan(one, state, jnp.array([1, 8, 2, -5], jnp.int32))
    assert flags.tolist() == [False, True, False, True]
    paper, pparams = jaxnav.make(maps=[corridor()], protocol="paper", goals_per_map=1, starts_per_goal=4)
    pstate = state_at(paper, pparams, (2, 3), (2, 5), 10)
    info = jax.jit(paper.step)(key, pstate, jnp.int32(8), pparams)[5]
    assert bool(info["invalid_action"]) and bool(info["collision"])  # the argmax rule: an illegal move collides


def test_action_mask_at_reset_and_after_a_step():
    """``env.action_mask(state)`` is the legal-move mask of a state: after reset (vmapped too) the protocol's rule
    at the start cell, and after a step exactly ``info["action_mask"]``."""
    from jaxnav.sim.rules import legal_moves

    for protocol in ("strict", "paper"):
        env, params = jaxnav.make(maps=[wall_map(), corridor()], protocol=protocol, goals_per_map=2,
                                  starts_per_goal=16)
        keys = jax.random.split(jax.random.key(0), 32)
        obs, states = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
        mask = jax.vmap(env.action_mask)(states)
        assert mask.shape == (32, 8) and mask.dtype == jnp.bool_
        np.testing.assert_array_equal(mask, jax.vmap(legal_moves, in_axes=(None, 0, None))(params.bank, states.env, env.protocol))
        if protocol == "strict":
            np.testing.assert_array_equal(mask, np.asarray(obs[:, :8]) > 0)
        actions = jax.random.randint(jax.random.key(1), (32,), 0, 8)
        _, new, _, _, _, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(keys, states, actions, params)
        np.testing.assert_array_equal(jax.vmap(env.action_mask)(new), info["action_mask"])
        _, one = env.reset(jax.random.key(3), params)
        np.testing.assert_array_equal(env.action_mask(one, params), jax.jit(env.action_mask)(one))


def test_mask_in_the_observation():
    env, params = jaxnav.make(maps=[wall_map()], goals_per_map=1, starts_per_goal=8, mask_in_obs=True)
    obs, state = env.reset(jax.random.key(0), params)
    assert isinstance(obs, jaxnav.Observation) and obs.action_mask.shape == (8,)
    np.testing.assert_array_equal(obs.action_mask, np.asarray(obs.vector[:8]) > 0)
    assert bool(env.observation_space(params).contains(obs))


@pytest.mark.parametrize("maps, words", [
    ([np.zeros((4, 4), np.uint8)], "bool array"),
    ([np.zeros((0, 4), bool)], "non-empty 2-D"),
    ([np.ones((4, 4), bool)], "every cell is blocked"),
    (["/no/such/file.map"], "no such map file"),
    ([], "empty list"),
    ([42], "expected a NumPy bool array"),
])
def test_make_bad_maps(maps, words):
    with pytest.raises(InputError, match=words):
        jaxnav.make(maps=maps)


def test_make_bad_options():
    with pytest.raises(InputError, match="unknown option 'goal_per_map'"):
        jaxnav.make(maps=[wall_map()], goal_per_map=2)
    with pytest.raises(InputError, match="protocol 'lenient'"):
        jaxnav.make(maps=[wall_map()], protocol="lenient")
    with pytest.raises(InputError, match="step_cost"):
        jaxnav.make(maps=[wall_map()], step_cost=-1)


@pytest.mark.parametrize("option, value, words", [
    ("shaping_gamma", float("nan"), "shaping_gamma must be a number in \\(0, 1\\], got nan"),
    ("shaping_gamma", 1.5, "shaping_gamma must be a number in \\(0, 1\\], got 1.5"),
    ("shaping_gamma", 0.0, "shaping_gamma must be a number in \\(0, 1\\], got 0.0"),
    ("max_distance", -1, "max_distance must be a number >= min_length \\(1.0; inf: every problem\\), got -1"),
    ("max_distance", 0.5, "max_distance must be a number >= min_length"),
    ("max_distance", float("nan"), "max_distance must be a number >= min_length .*, got nan"),
    ("goal_reward", float("inf"), "goal_reward must be a finite number >= 0, got inf"),
    ("goal_reward", -1.0, "goal_reward must be a finite number >= 0, got -1.0"),
    ("goal_reward", "1", "goal_reward must be a finite number >= 0, got '1'"),
    ("shaping", float("nan"), "shaping must be a finite number >= 0, got nan"),
    ("step_cost", float("nan"), "step_cost must be a finite number >= 0, got nan"),
    ("revisit_penalty", float("inf"), "revisit_penalty must be a finite number >= 0, got inf"),
    ("min_length", -1.0, "min_length must be a finite number >= 0, got -1.0"),
    ("max_length", float("nan"), "max_length must be a finite number >= 0, got nan"),
    ("max_length", 0.5, "max_length must be at least min_length \\(1.0\\), got 0.5"),
    ("goals_per_map", 2.5, "goals_per_map must be a positive integer, got 2.5"),
    ("goals_per_map", float("nan"), "goals_per_map must be a positive integer, got nan"),
    ("starts_per_goal", True, "starts_per_goal must be a positive integer, got True"),
    ("revisit_window", 0, "revisit_window must be a positive integer, got 0"),
    ("seed", -1, "seed must be an integer >= 0, got -1"),
    ("seed", "0", "seed must be an integer >= 0, got '0'"),
    ("field_dtype", "float64", "field_dtype must be one of float32, float16, got 'float64'"),
    ("mask_in_obs", "yes", "mask_in_obs must be True or False, got 'yes'"),
    ("cache_dir", 3, "cache_dir must be a folder"),
])
def test_make_checks_every_numeric_option(option, value, words):
    """NaN shaping_gamma made every reward NaN; max_distance=-1 made every reset draw the one shortest problem;
    a string, a bool for a count or a NaN count: each a one-line InputError naming the option and its value."""
    with pytest.raises(InputError, match=words) as err:
        jaxnav.make(maps=[wall_map()], **{"goals_per_map": 1, "starts_per_goal": 4, option: value})
    assert "\n" not in str(err.value)


def test_make_accepts_numpy_numbers_and_the_edges():
    env, params = jaxnav.make(maps=[wall_map()], goals_per_map=np.int64(1), starts_per_goal=4, shaping_gamma=1.0,
                              max_distance=1.0, goal_reward=np.float32(0.0), seed=np.int32(2), max_length=5.0)
    assert env.rewards.gamma == 1.0 and float(params.max_distance) == 1.0


def test_make_reads_a_folder_of_map_files(tmp_path):
    from jaxnav.maps.mapio import GridMap, write_map

    write_map(tmp_path / "a.map", GridMap("a", wall_map()))
    env, params = jaxnav.make(maps=tmp_path, goals_per_map=1, starts_per_goal=4)
    assert params.bank.names == ("a",)
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no .map files"):
        jaxnav.make(maps=tmp_path / "empty")


# ---------------------------------------------------------------------------- problems and rollout


def test_problems_from_a_numpy_map():
    grid = wall_map()
    probs = jaxnav.problems(grid, starts=[(2, 2), (22, 20)], goals=[(21, 21), (3, 3)])
    for i, (s, g) in enumerate([((2, 2), (21, 21)), ((22, 20), (3, 3))]):
        assert probs.optimal[i] == pytest.approx(distance_field(grid, g)[s], rel=1e-6)
    from jaxnav.sim.gymnax_env import octile_steps

    # an optimal length a + b sqrt2 has a + b moves
    expected = octile_steps(np.array([distance_field(grid, (21, 21))[2, 2], distance_field(grid, (3, 3))[22, 20]]))
    np.testing.assert_array_equal(probs.astar_steps, expected)
    np.testing.assert_array_equal(probs.budgets("strict"), 2 * expected)
    single = jaxnav.problems(grid, (2, 2), (2, 5))
    assert len(single) == 1 and single.optimal[0] == pytest.approx(3.0)


@pytest.mark.parametrize("starts, goals, words", [
    ([(4, 12)], [(0, 0)], "start 0 \\(4, 12\\) is on a blocked cell"),
    ([(0, 0)], [(30, 1)], "goal 0 \\(30, 1\\) lies outside the 24x24 map"),
    ([(0, 0), (1, 1)], [(2, 2)], "2 starts but 1 goals"),
    ([(0.5, 1.0)], [(2, 2)], "must be integers"),
    ([[0, 0, 0]], [(2, 2)], "shape \\[N, 2\\]"),
])
def test_problems_bad_input(starts, goals, words):
    with pytest.raises(InputError, match=words):
        jaxnav.problems(wall_map(), starts, goals)


def test_problems_refuse_an_unreachable_goal():
    """A goal walled off from its start has no A* length and no budget: a one-line error naming the problem, its
    start and goal, instead of a problem that every agent 'times out' on at step 0."""
    grid = wall_map()
    grid[:, 12] = True  # the wall now splits the map in two
    with pytest.raises(InputError, match=r"problem 1: goal \(3, 20\) cannot be reached from start \(2, 2\) on map "
                                         r"'map0' \(1 of 2 problems have no path\)") as err:
        jaxnav.problems(grid, [(2, 2), (2, 2)], [(20, 3), (3, 20)])
    assert "\n" not in str(err.value)
    probs = jaxnav.problems(grid, [(2, 2), (2, 20)], [(20, 3), (3, 22)])  # both on their own side: fine
    assert np.isfinite(probs.optimal).all() and (probs.astar_steps > 0).all()


def lstm_agent(seed: int = 0) -> jaxnav.Agent:
    cfg = ModelConfig(kind="lstm", hidden=12)
    return jaxnav.Agent("lstm", make_policy(cfg), init_params(cfg, jax.random.PRNGKey(seed)))


def test_rollout_of_an_agent_equals_the_numpy_reference():
    grid = wall_map()
    rng = np.random.default_rng(0)
    free = np.argwhere(~grid)
    pick = free[rng.choice(len(free), size=(12, 2))]
    probs = jaxnav.problems(grid, pick[:, 0], pick[:, 1])
    agent = lstm_agent(1)
    cfg = ModelConfig(kind="lstm", hidden=12)
    init_np, apply_np = numpy_policy(cfg, agent.params)
    for protocol in ("strict", "paper"):
        out = jaxnav.rollout(agent, probs, protocol=protocol)
        ref = rollout_reference(init_np, apply_np, [grid], probs.batch, jaxnav.api.protocol_of(protocol))
        for i, ep in enumerate(ref):
            assert (bool(out.success[i]), bool(out.collision[i]), bool(out.timeout[i]), int(out.steps[i])) == \
                (ep.success, ep.collision, ep.timeout, ep.steps), (protocol, i)
            np.testing.assert_array_equal(out.walk(i), np.asarray(ep.cells))
            assert out.length[i] == pytest.approx(ep.length, rel=1e-5)


def test_rollout_of_the_planners_by_name():
    grid = wall_map()
    probs = jaxnav.problems(grid, [(2, 2), (22, 2)], [(21, 21), (2, 20)])
    for name in ("dstar-lite", "lrta", "bug2", "greedy"):
        out = jaxnav.rollout(name, probs)
        assert out.agent == name and len(out.cells) == 2
        for i, cells in enumerate(out.walks()):
            assert cells.shape == (int(out.steps[i]) + 1, 2)
            np.testing.assert_array_equal(cells[0], probs.start[i])
            moves = np.diff(cells, axis=0)
            assert (np.abs(moves) <= 1).all()  # one of the 8 moves (or staying) each step
            if out.success[i]:
                np.testing.assert_array_equal(cells[-1], probs.goal[i])
    assert jaxnav.rollout("dstar-lite", probs).success.all()
    with pytest.raises(InputError, match="unknown planner 'astar'") as err:
        jaxnav.rollout("astar", probs)
    assert "planners: " + ", ".join(jaxnav.agent_names()) in str(err.value)  # the one registry's names
    window = jaxnav.rollout("window-field-m16-k4", probs)  # the device planner on a 16-cell knowledge window
    assert window.agent == "window-field-m16-k4" and window.success.all()
    with pytest.raises(ConfigError, match="window.size"):
        jaxnav.rollout("window-field-m24-k4", probs)
    with pytest.raises(InputError, match="jaxnav.problems"):
        jaxnav.rollout("greedy", [(0, 0)])


def test_agent_names_are_the_one_registry():
    from jaxnav.agents.registry import Agent, build_agent
    from jaxnav.evaluation.experiments import select_agents
    from jaxnav.planning.online import PLANNERS

    names = jaxnav.agent_names()
    assert names == (*PLANNERS, "window-field-mM-kK")
    assert {"greedy", "bug2", "lrta", "dstar-lite", "replan-astar"} <= set(names)
    for name in PLANNERS:  # the library and the evaluation build the same agent of a name
        assert build_agent(name) == Agent(name) == select_agents({}, [name])[name]
        assert build_agent(name).on_host and build_agent(name).policy is None
    device = build_agent("window-field-m16-k4")
    assert isinstance(device, jaxnav.Agent) and not device.on_host
    assert device.name == device.policy.name == "window-field-m16-k4" and device.params == {}
    assert select_agents({}, ["window-field-m16-k4"])["window-field-m16-k4"].policy.name == device.policy.name
    with pytest.raises(JaxnavError, match="'dstar-lite' is a classic planner run on the host"):
        build_agent("dstar-lite").init_carry()
    assert build_agent("window-field-m16") is None and build_agent("astar") is None


def uniform_agent() -> jaxnav.Agent:
    policy = Policy("uniform", lambda: (), lambda p, c, obs, key: (c, jnp.zeros(NUM_MOVES, jnp.float32)))
    return jaxnav.Agent("uniform", policy, {})


def test_sampling_agents_choose_independently():
    grid = np.zeros((9, 9), bool)
    n = 400
    probs = jaxnav.problems(grid, np.tile([4, 4], (n, 1)), np.tile([0, 8], (n, 1)))
    sampler = uniform_agent().sampling()
    out = jaxnav.rollout(sampler, probs, key=jax.random.key(7))
    first = np.array([tuple(c[1] - c[0]) for c in out.cells])
    moves = {(int(DROW[k]), int(DCOL[k])): k for k in range(8)}
    counts = np.bincount([moves[tuple(m)] for m in first], minlength=8)
    assert counts.min() > 0.5 * n / 8 and counts.max() < 1.5 * n / 8  # 8 legal moves, about n/8 each
    # the same key gives the same walks; another key other walks
    again = jaxnav.rollout(sampler, probs, key=jax.random.key(7))
    assert all(np.array_equal(a, b) for a, b in zip(out.cells, again.cells))
    other = jaxnav.rollout(sampler, probs, key=jax.random.key(8))
    assert not all(np.array_equal(a, b) for a, b in zip(out.cells, other.cells))
    # the deterministic agent (argmax of equal logits: the first legal move) is unchanged by the key
    plain = jaxnav.rollout(uniform_agent(), probs, key=jax.random.key(8))
    assert {tuple(c[1] - c[0]) for c in plain.cells} == {(0, 1)}


def test_rollout_keys_do_not_depend_on_the_layout():
    from jaxnav.sim.rollout import rollout

    grid = np.zeros((9, 9), bool)
    probs = jaxnav.problems(grid, np.tile([4, 4], (10, 1)), np.tile([0, 8], (10, 1)))
    sampler = uniform_agent().sampling()
    key = jax.random.key(3)
    whole = rollout(sampler.policy, {}, probs.bank, probs.batch, jaxnav.Protocol.strict(), record_cells=True,
                    key=key)
    chunked = rollout(sampler.policy, {}, probs.bank, probs.batch, jaxnav.Protocol.strict(), record_cells=True,
                      key=key, chunk=3)
    np.testing.assert_array_equal(whole.cells, chunked.cells)
    part = rollout(sampler.policy, {}, probs.bank, probs.batch.take(np.arange(4, 10)), jaxnav.Protocol.strict(),
                   record_cells=True, key=key, rows=np.arange(4, 10))
    np.testing.assert_array_equal(whole.cells[4:], part.cells)


def test_agent_act_one_step():
    agent = lstm_agent(2)
    grid = corridor()
    probs = jaxnav.problems(grid, [(1, 1)], [(3, 5)])
    env, params = jaxnav.make(maps=[grid], goals_per_map=1, starts_per_goal=4)
    state = state_at(env, params, (1, 1), (3, 5), int(probs.astar_steps[0]))
    from jaxnav.sim.gymnax_env import observe_episode

    obs, legal = observe_episode(params, env.protocol, state)
    carry = agent.init_carry()
    carry, action = agent.act(agent.params, carry, obs, jax.random.key(0))
    assert bool(legal[int(action)])
    out = jaxnav.rollout(agent, probs)
    move = out.cells[0][1] - out.cells[0][0]
    assert (int(DROW[int(action)]), int(DCOL[int(action)])) == tuple(move.tolist())


def test_plot_paths_draws_every_walk(tmp_path):
    grid = wall_map()
    probs = jaxnav.problems(grid, [(2, 2), (22, 2)], [(21, 21), (2, 20)])
    out = jaxnav.rollout("dstar-lite", probs)
    fig = jaxnav.plot_paths(grid, probs, out, path=tmp_path / "walks.png")
    assert (tmp_path / "walks.png").stat().st_size > 1000
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "dstar-lite" or ln.get_label().startswith("_")]
    assert len(lines) >= 2
    assert jaxnav.plot_paths(probs, out) is not None
    with pytest.raises(InputError):
        jaxnav.plot_paths(grid, probs, "not an outcome")


def test_plot_paths_draws_the_grid_it_is_given():
    """The grid argument is what is drawn (it used to be ignored for the problems' own map); a grid of another shape
    is a one-line error naming both sizes."""
    import matplotlib

    matplotlib.use("Agg")
    grid = wall_map()
    probs = jaxnav.problems(grid, [(2, 2)], [(21, 21)])
    out = jaxnav.rollout("greedy", probs)
    other = grid.copy()
    other[0:3, 20:24] = True  # the same size, other cells
    drawn = np.asarray(jaxnav.plot_paths(other, probs, out).axes[0].get_images()[0].get_array())
    np.testing.assert_array_equal(drawn, other)
    np.testing.assert_array_equal(np.asarray(jaxnav.plot_paths(probs, out).axes[0].get_images()[0].get_array()), grid)
    with pytest.raises(InputError, match="plot_paths: the map given is 30x24 but the problems are on the 24x24 map "
                                         "'map0'") as err:
        jaxnav.plot_paths(np.zeros((30, 24), bool), probs, out)
    assert "\n" not in str(err.value)
    with pytest.raises(InputError, match="expected a bool array"):
        jaxnav.plot_paths(np.zeros((24, 24), np.uint8), probs, out)


def test_outcome_and_problems_print_short():
    grid = wall_map()
    probs = jaxnav.problems(grid, [(2, 2), (22, 2), (2, 20)], [(21, 21), (2, 20), (2, 22)])
    out = jaxnav.rollout("dstar-lite", probs)
    text = repr(out)
    assert str(out) == text and "\n" not in text and len(text) < 300
    n_steps = float(np.mean(out.steps))
    assert text.startswith("Outcome(agent='dstar-lite', 3 problems: 3 success, 0 collision, 0 timeout; success rate "
                           f"1.000, mean steps {n_steps:.1f}; arrays success/collision/timeout/steps/length/optimal "
                           "[3], cells 3 walks of [L_i, 2]")
    assert f"({sum(len(c) for c in out.walks())} cells))" in text
    assert repr(probs) == ("Problems(3 problems of 'custom' on 'map0' 24x24; start/goal [3, 2], "
                           "optimal/astar_steps [3])")
    assert str(probs) == repr(probs)


def test_load_agent_errors(tmp_path):
    with pytest.raises(JaxnavError, match="no such run folder"):
        jaxnav.load_agent(tmp_path / "missing")
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "config.yaml").write_text("task: robot\n")
    with pytest.raises(JaxnavError, match="laser-scanner robot run"):
        jaxnav.load_agent(robot)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(JaxnavError, match="not a run folder"):
        jaxnav.load_agent(empty)


def test_load_agent_of_a_trained_run(tmp_path):
    """A tiny run folder: the agent it loads is the one its parameters describe, and a wrong name is an error."""
    from jaxnav.training.runs import model_file, save_params

    cfg = ModelConfig(kind="lstm", hidden=12)
    params = init_params(cfg, jax.random.PRNGKey(4))
    run = tmp_path / "run"
    (run / "models").mkdir(parents=True)
    import yaml

    from jaxnav.training import config as config_lib

    config = config_lib.from_dict({"models": [{"kind": "lstm", "hidden": 12}]})
    (run / "config.yaml").write_text(yaml.safe_dump(config_lib.to_dict(config)))
    (run / "summary.json").write_text(json.dumps({}))
    (run / "metrics.jsonl").write_text("")
    save_params(model_file(run, cfg.model_key), params)
    agent = jaxnav.load_agent(run)
    assert agent.name == cfg.model_key
    chex.assert_trees_all_equal(agent.params, params)
    with pytest.raises(JaxnavError, match="no model 'mlp'"):
        jaxnav.load_agent(run, "mlp")
    (model_file(run, cfg.model_key)).unlink()
    with pytest.raises(JaxnavError, match="not found"):
        jaxnav.load_agent(run)



def test_reset_observation_from_the_pool_equals_observing_the_bank():
    from jaxnav.sim.gymnax_env import start_episode
    from jaxnav.sim.rules import legal_moves, observe_state

    for protocol in ("strict", "paper", jaxnav.Protocol.strict(range_cap=2.0)):
        env, params = jaxnav.make(maps=[wall_map(), corridor()], protocol=protocol, goals_per_map=2,
                                  starts_per_goal=16)

        def both(i, env=env, params=params):
            state = start_episode(params, env.protocol, env.rewards, i)
            bank = (observe_state(params.bank, state.env, env.protocol.range_cap),
                    legal_moves(params.bank, state.env, env.protocol))
            return (state.obs, state.legal), bank  # what the reset carries, from the pool's row

        (obs, legal), (want_obs, want_legal) = jax.jit(jax.vmap(both))(jnp.arange(len(params.pool.distance)))
        np.testing.assert_array_equal(obs, want_obs)
        np.testing.assert_array_equal(legal, want_legal)


@pytest.mark.parametrize("protocol", ["strict", "paper"])
def test_env_step_equals_the_functional_core(protocol):
    """NavEnv.step (the reset's observation from the pool) = step_episode + observe_episode, the pieces PPO runs."""
    from jaxnav.sim.gymnax_env import observe_episode, step_episode
    from jaxnav.sim.rules import legal_moves, observe_state

    env, params = jaxnav.make(maps=[wall_map()], protocol=protocol, goals_per_map=3, starts_per_goal=16,
                              max_length=20.0, seed=3)
    keys = jax.random.split(jax.random.key(1), 32)
    _, state = jax.vmap(env.reset, in_axes=(0, None))(keys, params)

    def core(key, state, action):
        _, legal = observe_episode(params, env.protocol, state)
        new, info = step_episode(params, env.protocol, env.rewards, state, action, legal, key, params.max_distance)
        return observe_episode(params, env.protocol, new) + (new, info.reward)

    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    ref = jax.jit(jax.vmap(core))
    for t in range(40):
        keys = jax.random.split(jax.random.key(100 + t), 32)
        actions = jax.random.randint(jax.random.key(t), (32,), 0, 8)
        obs, new, reward, terminated, truncated, info = step(keys, state, actions, params)
        want_obs, want_mask, want_state, want_reward = ref(keys, state, actions)
        np.testing.assert_array_equal(obs, want_obs)
        np.testing.assert_array_equal(info["action_mask"], want_mask)
        np.testing.assert_array_equal(reward, want_reward)
        chex.assert_trees_all_equal(new, want_state)
        # the legal moves and the observation the state carries are those of its cell (the bank's, recomputed)
        np.testing.assert_array_equal(new.legal, jax.vmap(lambda e: legal_moves(params.bank, e, env.protocol))(new.env))
        np.testing.assert_array_equal(new.obs, jax.vmap(lambda e: observe_state(params.bank, e))(new.env))
        np.testing.assert_array_equal(obs, new.obs)
        state = new
    assert int(np.asarray(state.env.steps).min()) < 40  # episodes ended and were reset on the way


@pytest.mark.parametrize("field, value", [("revisit_penalty", -1.0), ("step_cost", -0.1), ("step_cost", float("inf")),
                                          ("shaping_gamma", 1.5), ("shaping", float("nan")), ("goal_reward", -1.0),
                                          ("revisit_window", 0), ("goal_reward", 0.0), ("shaping_gamma", 1.0)])
def test_reward_settings_follow_makes_rule(field, value):
    """One reward settings object and one rule (sim.gymnax_env.reward_error) for jaxnav.make and PPO: a value is
    refused by both, naming the key (``ppo.KEY`` / ``make: KEY``), or accepted by both, with the same defaults."""
    from jaxnav.sim.gymnax_env import MAKE_OPTIONS, REWARD_DEFAULTS, RewardSettings, reward_error
    from jaxnav.training import ppo

    assert {k: getattr(ppo.PPOSettings(), k) for k in REWARD_DEFAULTS} == REWARD_DEFAULTS
    assert {k: MAKE_OPTIONS[k][0] for k in REWARD_DEFAULTS} == REWARD_DEFAULTS
    settings = ppo.PPOSettings(**{field: value})
    message = reward_error({**REWARD_DEFAULTS, field: value})
    if message is None:  # accepted: PPO trains on exactly these settings
        assert settings.validate().rewards == RewardSettings.from_options({**REWARD_DEFAULTS, field: value})
        return
    with pytest.raises(ConfigError, match=rf"^ppo\.{field} must be .*, got {re.escape(repr(value))}$"):
        settings.validate()
    with pytest.raises(InputError, match=rf"^make: {field} must be .*, got {re.escape(repr(value))}$"):
        jaxnav.make(maps=[wall_map()], **{field: value})
    with pytest.raises(ConfigError, match=rf"^rewards: {field} must be"):
        RewardSettings.from_options({**REWARD_DEFAULTS, field: value})
