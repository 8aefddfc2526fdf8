"""The functional environment: protocol settings, hand-written step sequences with known answers."""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.errors import ConfigError
from jaxnav.maps.mapio import GridMap
from jaxnav.moves import SQRT2
from jaxnav.sim.bank import ScenarioBatch, build_bank
from jaxnav.sim.rules import Protocol, choose_action, legal_moves, observe_state, reset, step, step_budget

E, SE, S, SW, W, NW, N, NE = range(8)


def one_hot(k: int, second: int | None = None):
    """Logits preferring move ``k``, then ``second``."""
    logits = np.zeros(8, np.float32)
    logits[k] = 2.0
    if second is not None:
        logits[second] = 1.0
    return jnp.asarray(logits)


@pytest.fixture
def tiny_bank(tiny_maze):
    # a second map first, so the tiny maze sits at a non-zero offset in the bank
    return build_bank([GridMap("other", np.zeros((3, 4), bool)), GridMap("tiny", tiny_maze)])


def step_logits(bank, state, logits, protocol):
    """What the rollout does with a policy's logits: the protocol's move choice, then the integer step."""
    legal = legal_moves(bank, state, protocol)
    return step(bank, state, choose_action(logits, legal, protocol.move_rule), protocol, legal)


def start_state(bank, start, goal, protocol, astar_steps=10, map_index=1):
    row = ScenarioBatch(map_index=jnp.int32(map_index), start=jnp.asarray(start, jnp.int32),
                        goal=jnp.asarray(goal, jnp.int32), optimal=jnp.float32(0), astar_steps=jnp.int32(astar_steps))
    return reset(bank, row, protocol)


def run(bank, state, moves, protocol):
    for k in moves:
        state = step_logits(bank, state, one_hot(*k) if isinstance(k, tuple) else one_hot(k), protocol)
    return state


def test_protocol_presets_and_validation():
    strict = Protocol.strict()
    assert strict == Protocol() and hash(strict) == hash(Protocol())
    assert (strict.cut_corners, strict.goal_radius, strict.budget_factor, strict.budget_steps, strict.move_rule) == \
        (False, 0.0, 2.0, None, "masked")
    paper = Protocol.paper()
    assert (paper.cut_corners, paper.goal_radius, paper.budget_factor, paper.budget_steps, paper.move_rule) == \
        (True, 1.0, None, 1000, "argmax")
    assert Protocol.paper("masked").name == "paper-masked" and Protocol.paper("masked").move_rule == "masked"
    assert Protocol(budget_steps=7).budget_factor is None
    for bad in [dict(budget_factor=2.0, budget_steps=5), dict(move_rule="greedy"), dict(budget_steps=0),
                dict(budget_factor=-1.0), dict(goal_radius=-0.5), dict(range_cap=0.0), dict(budget_steps=2.5)]:
        with pytest.raises(ConfigError):
            Protocol(**bad)


@pytest.mark.parametrize("field, value, words", [
    ("cut_corners", "no", "cut_corners must be True or False, got 'no'"),
    ("cut_corners", 1, "cut_corners must be True or False, got 1"),
    ("cut_corners", None, "cut_corners must be True or False, got None"),
    ("goal_radius", math.nan, "goal_radius must be a finite number, got nan"),
    ("goal_radius", math.inf, "goal_radius must be a finite number, got inf"),
    ("goal_radius", "1", "goal_radius must be a finite number, got '1'"),
    ("goal_radius", True, "goal_radius must be a finite number, got True"),
    ("goal_radius", None, "goal_radius must be a finite number >= 0, got None"),
    ("budget_factor", math.nan, "budget_factor must be a finite number, got nan"),
    ("budget_factor", math.inf, "budget_factor must be a finite number, got inf"),
    ("budget_factor", 0.0, "budget_factor must be positive, got 0.0"),
    ("budget_steps", math.inf, "budget_steps must be a finite number, got inf"),
    ("budget_steps", math.nan, "budget_steps must be a finite number, got nan"),
    ("budget_steps", "1000", "budget_steps must be a finite number, got '1000'"),
    ("budget_steps", -3, "budget_steps must be a positive integer, got -3"),
    ("range_cap", math.inf, "range_cap must be a finite number, got inf"),
    ("range_cap", math.nan, "range_cap must be a finite number, got nan"),
    ("range_cap", -1.0, "range_cap must be positive, got -1.0"),
    ("move_rule", ["masked"], "move_rule \\['masked'\\] is not one of masked, argmax"),
    ("name", 3, "name must be a non-empty string, got 3"),
])
def test_protocol_fields_are_type_and_range_checked(field, value, words):
    """A truthy string for a bool (``cut_corners="no"`` would cut corners under a protocol named strict), a NaN or
    infinite number, a string for a number: a one-line ConfigError naming the field and the value."""
    with pytest.raises(ConfigError, match=words) as err:
        Protocol(**{field: value})
    assert "\n" not in str(err.value)


def test_protocol_accepts_numpy_scalars_and_integral_floats():
    assert Protocol(cut_corners=np.bool_(True)).cut_corners is True
    assert Protocol(goal_radius=np.float32(1.0), range_cap=np.int64(3)) == Protocol(goal_radius=1.0, range_cap=3.0)
    steps = Protocol(budget_steps=1000.0)
    assert steps.budget_steps == 1000 and isinstance(steps.budget_steps, int) and steps == Protocol(budget_steps=1000)


def test_step_budget_rules():
    np.testing.assert_array_equal(step_budget(Protocol(), np.array([0, 3, 5]), xp=np), [0, 6, 10])
    np.testing.assert_array_equal(step_budget(Protocol(budget_factor=1.5), jnp.array([3, 4])), [5, 6])
    np.testing.assert_array_equal(step_budget(Protocol(budget_steps=9), np.array([1, 100]), xp=np), [9, 9])


def test_walk_to_goal_then_frozen(tiny_bank):
    proto = Protocol.strict()
    state = start_state(tiny_bank, (0, 0), (0, 4), proto)
    assert int(state.prev_action) == E and int(state.budget) == 20 and not bool(state.done)
    state = run(tiny_bank, state, [E, E, E], proto)
    assert not bool(state.done) and state.pos.tolist() == [0, 3]
    state = run(tiny_bank, state, [E], proto)
    assert bool(state.success) and bool(state.done) and int(state.steps) == 4
    assert float(state.length) == 4.0
    frozen = run(tiny_bank, state, [W, S], proto)
    chex.assert_trees_all_equal(frozen, state)


def test_diagonal_path_length_and_observation(tiny_bank):
    proto = Protocol.strict()
    # the tiny maze has no free 2x2 block, so no legal diagonal: use the open 3x4 map (index 0)
    state = start_state(tiny_bank, (0, 0), (2, 3), proto, map_index=0)
    obs = np.asarray(observe_state(tiny_bank, state))
    np.testing.assert_allclose(obs[:8], [3, 2 * SQRT2, 2, 0, 0, 0, 0, 0], rtol=1e-6)
    assert obs[8] == pytest.approx(math.atan2(2, 3)) and obs[9] == pytest.approx(math.sqrt(13))
    assert obs[10] == SE  # the initial previous action points at the goal
    state = run(tiny_bank, state, [SE, SE, E], proto)
    assert bool(state.success) and int(state.steps) == 3
    assert float(state.length) == pytest.approx(1 + 2 * SQRT2)
    assert int(state.prev_action) == E
    # in the tiny maze, (3, 2) SW to (4, 1) would cut the blocked corner (3, 1): masked takes S
    state = start_state(tiny_bank, (3, 2), (4, 0), proto)
    state = step_logits(tiny_bank, state, one_hot(SW, S), proto)
    assert state.pos.tolist() == [4, 2] and int(state.prev_action) == S


def test_masked_takes_best_legal_and_argmax_collides(tiny_bank):
    # From (0, 0) SE is blocked; the second choice S is legal.
    masked = start_state(tiny_bank, (0, 0), (4, 4), Protocol.strict())
    masked = step_logits(tiny_bank, masked, one_hot(SE, S), Protocol.strict())
    assert masked.pos.tolist() == [1, 0] and int(masked.prev_action) == S and not bool(masked.done)
    strict_argmax = Protocol.strict(move_rule="argmax")
    hit = start_state(tiny_bank, (0, 0), (4, 4), strict_argmax)
    hit = step_logits(tiny_bank, hit, one_hot(SE, S), strict_argmax)
    assert bool(hit.collision) and bool(hit.done) and not bool(hit.success) and not bool(hit.timeout)
    assert hit.pos.tolist() == [0, 0] and int(hit.steps) == 1 and float(hit.length) == 0.0


def test_corner_cutting_only_under_the_paper_rules(tiny_bank):
    # From (1, 4) SW to (2, 3) is free but cuts the blocked corner (1, 3).
    strict = Protocol.strict(move_rule="argmax")
    state = start_state(tiny_bank, (1, 4), (4, 2), strict)
    assert not bool(legal_moves(tiny_bank, state, strict)[SW])
    assert bool(step_logits(tiny_bank, state, one_hot(SW), strict).collision)
    paper = Protocol.paper()
    state = start_state(tiny_bank, (1, 4), (4, 2), paper)
    assert bool(legal_moves(tiny_bank, state, paper)[SW])
    state = step_logits(tiny_bank, state, one_hot(SW), paper)
    assert state.pos.tolist() == [2, 3] and not bool(state.done)
    # the observed range stays the dataset's (no corner cutting): range SW is 0 at (1, 4)
    assert float(observe_state(tiny_bank, start_state(tiny_bank, (1, 4), (4, 2), paper))[SW]) == 0.0


def test_goal_radius(tiny_bank):
    paper = Protocol.paper()
    assert bool(start_state(tiny_bank, (0, 3), (0, 4), paper).success)  # distance 1: reached at reset
    state = start_state(tiny_bank, (0, 2), (1, 4), paper)  # distance sqrt(5)
    state = step_logits(tiny_bank, state, one_hot(E), paper)  # (0, 3): distance sqrt(2) > 1
    assert not bool(state.done)
    state = step_logits(tiny_bank, state, one_hot(E), paper)  # (0, 4): distance 1
    assert bool(state.success) and int(state.steps) == 2
    # radius 1.5 also accepts the diagonal neighbour
    wide = Protocol.strict(goal_radius=1.5)
    assert bool(start_state(tiny_bank, (0, 3), (1, 4), wide).success)
    assert not bool(start_state(tiny_bank, (0, 3), (1, 4), Protocol.strict()).success)


def test_timeout_after_budget(tiny_bank):
    proto = Protocol.strict(budget_steps=3)
    state = start_state(tiny_bank, (0, 0), (0, 4), proto)
    state = run(tiny_bank, state, [E, W], proto)
    assert not bool(state.done)
    state = run(tiny_bank, state, [E], proto)
    assert bool(state.timeout) and bool(state.done) and not bool(state.success) and int(state.steps) == 3
    by_factor = Protocol.strict(budget_factor=1.0)
    state = start_state(tiny_bank, (0, 0), (0, 4), by_factor, astar_steps=4)
    state = run(tiny_bank, state, [E, E, W, W], by_factor)
    assert bool(state.timeout) and int(state.steps) == 4


def test_masked_agent_with_no_legal_move_stays_and_times_out():
    blocked = np.ones((3, 3), bool)
    blocked[1, 1] = False
    blocked[0, 0] = False  # a free cell that cannot be reached (corner rule)
    bank = build_bank([GridMap("cell", blocked)])
    proto = Protocol.strict(budget_steps=2)
    state = start_state(bank, (1, 1), (0, 0), proto, map_index=0)
    assert not np.asarray(legal_moves(bank, state, proto)).any()
    state = run(bank, state, [NW, NW], proto)
    assert state.pos.tolist() == [1, 1] and bool(state.timeout) and not bool(state.collision)


def test_start_on_goal_is_success_at_reset(tiny_bank):
    state = start_state(tiny_bank, (2, 2), (2, 2), Protocol.strict(), astar_steps=0)
    assert bool(state.success) and bool(state.done) and int(state.steps) == 0 and not bool(state.timeout)


def test_step_compiles_once_per_shape(tiny_bank):
    proto = Protocol.strict()

    def batch_step(bank, state, logits):
        return jax.vmap(step_logits, in_axes=(None, 0, 0, None))(bank, state, logits, proto)

    jitted = jax.jit(chex.assert_max_traces(batch_step, n=1))
    rows = ScenarioBatch(map_index=jnp.array([1, 1, 0]), start=jnp.array([[0, 0], [2, 2], [1, 1]]),
                         goal=jnp.array([[0, 4], [4, 0], [2, 3]]), optimal=jnp.zeros(3),
                         astar_steps=jnp.array([4, 3, 2]))
    state = jax.vmap(reset, in_axes=(None, 0, None))(tiny_bank, rows, proto)
    rng = np.random.default_rng(0)
    for _ in range(5):  # new values, same shapes: no new trace
        state = jitted(tiny_bank, state, jnp.asarray(rng.normal(size=(3, 8)), jnp.float32))
    with pytest.raises(AssertionError):  # a new shape retraces and trips the counter
        jitted(tiny_bank, jax.tree_util.tree_map(lambda a: a[:2], state), jnp.zeros((2, 8)))


def test_integer_step_illegal_move_stays_under_strict_and_collides_under_argmax(tiny_bank):
    # From (0, 0) SE is blocked in the tiny maze.
    strict = Protocol.strict()
    state = start_state(tiny_bank, (0, 0), (4, 4), strict)
    stayed = step(tiny_bank, state, jnp.int32(SE), strict)
    assert stayed.pos.tolist() == [0, 0] and int(stayed.steps) == 1 and not bool(stayed.done)
    assert int(stayed.prev_action) == SE and float(stayed.length) == 0.0
    moved = step(tiny_bank, state, jnp.int32(S), strict)
    assert moved.pos.tolist() == [1, 0] and float(moved.length) == 1.0
    argmax = Protocol.strict(move_rule="argmax")
    hit = step(tiny_bank, start_state(tiny_bank, (0, 0), (4, 4), argmax), jnp.int32(SE), argmax)
    assert bool(hit.collision) and bool(hit.done) and hit.pos.tolist() == [0, 0]


def test_the_masking_rule():
    from jaxnav.sim.rules import ILLEGAL_LOGIT, mask_logits

    logits = jnp.asarray([[3.0, 1.0, 2.0, 0, 0, 0, 0, 0], [1.0, 2.0, 0, 0, 0, 0, 0, 0]])
    legal = jnp.asarray([[False, True, True] + [False] * 5, [False] * 8])
    out = np.asarray(mask_logits(logits, legal))
    assert out[0].tolist() == [ILLEGAL_LOGIT, 1.0, 2.0] + [ILLEGAL_LOGIT] * 5
    assert out[1].tolist() == np.asarray(logits[1]).tolist()  # no legal move at all: the logits are kept
    assert int(choose_action(logits[0], legal[0], "masked")) == 2 and int(choose_action(logits[0], legal[0], "argmax")) == 0
    probs = np.asarray(jax.nn.softmax(mask_logits(logits, legal)))
    assert probs[0, 0] == 0.0 and np.isfinite(np.asarray(jax.nn.log_softmax(mask_logits(logits, legal)))).all()
