"""Models: parameter counts, the Flax forward pass against the NumPy one, input scaling, carries."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.agents.config import ModelConfig, scale_obs, scale_obs_np
from jaxnav.agents.networks import flax_policy, init_params, make_policy, param_count, param_shapes
from jaxnav.testing.networks import numpy_policy

NO_KEY = np.zeros(2, np.uint32)  # the networks are deterministic: Policy.apply's key is unused


def step_of(policy):
    """``(params, carry, obs) -> (carry, logits)``: one step of ``policy`` (its key fixed)."""
    return lambda params, carry, obs: policy.apply(params, carry, obs, NO_KEY)


def stepper(policy):
    """:func:`step_of`, jitted."""
    return jax.jit(step_of(policy))

KIND_CONFIGS = {
    "lstm": ModelConfig(kind="lstm"),
    "lstm-deep-in": ModelConfig(kind="lstm-deep-in"),
    "lstm-deep-out": ModelConfig(kind="lstm-deep-out"),
    "lstm-stack": ModelConfig(kind="lstm-stack"),
    "mlp": ModelConfig(kind="mlp"),
}


def _by_hand_count(cfg: ModelConfig) -> int:
    """Parameter count worked out from the layer sizes, independently of Flax."""
    def lstm(n_in, h):
        return 4 * h * (n_in + h) + 4 * h

    def dense(n_in, n_out):
        return n_in * n_out + n_out

    if cfg.kind == "mlp":
        sizes = (11, *cfg.mlp_hidden, 8)
        return sum(dense(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
    h = cfg.hidden
    if cfg.kind == "lstm":
        return lstm(11, h) + dense(h, 8)
    if cfg.kind == "lstm-stack":
        return lstm(11, h) + (cfg.stack_layers - 1) * lstm(h, h) + dense(h, 8)
    widths = cfg.deep_dense
    if cfg.kind == "lstm-deep-in":
        sizes = (11, *widths)
        return sum(dense(a, b) for a, b in zip(sizes[:-1], sizes[1:])) + lstm(widths[-1], h) + dense(h, 8)
    sizes = (h, *widths, 8)
    return lstm(11, h) + sum(dense(a, b) for a, b in zip(sizes[:-1], sizes[1:]))


def random_params(cfg: ModelConfig, seed: int):
    """Parameters of ``cfg`` with random values everywhere (biases too), without compiling an init."""
    rng = np.random.default_rng(seed)
    return jax.tree_util.tree_map(lambda s: jnp.asarray(rng.normal(0.0, 0.5, s.shape), s.dtype), param_shapes(cfg))


def test_paper_lstm_has_1256_parameters():
    params = init_params(ModelConfig(kind="lstm"), jax.random.key(0))
    assert param_count(params) == 1256
    shapes = jax.tree_util.tree_map(lambda a: a.shape, params)
    assert shapes["head"] == {"kernel": (12, 8), "bias": (8,)}
    assert shapes["lstm_0"]["ii"] == {"kernel": (11, 12)} and shapes["lstm_0"]["hi"] == {"kernel": (12, 12), "bias": (12,)}


def test_paper_mlp_has_13768_parameters():
    assert param_count(param_shapes(ModelConfig(kind="mlp"))) == 13768


@pytest.mark.parametrize("kind", list(KIND_CONFIGS))
def test_param_count_matches_layer_arithmetic(kind):
    cfg = KIND_CONFIGS[kind]
    assert param_count(param_shapes(cfg)) == _by_hand_count(cfg)
    wider = dataclasses.replace(cfg, hidden=5, deep_dense=(7, 3), mlp_hidden=(9, 4), stack_layers=3)
    assert param_count(param_shapes(wider)) == _by_hand_count(wider)


def _random_obs(rng: np.random.Generator, n: int) -> np.ndarray:
    """f32[n, 11] raw observations, some with ranges past the cap."""
    ranges = rng.choice([0.0, 1.0, 2.0, math.sqrt(2), 7.0, 49.0, 80.0, 300.0], size=(n, 8))
    angle = rng.uniform(-math.pi, math.pi, size=(n, 1))
    dist = rng.uniform(0.0, 400.0, size=(n, 1))
    prev = rng.integers(0, 8, size=(n, 1))
    return np.concatenate([ranges, angle, dist, prev], axis=1).astype(np.float32)


@pytest.mark.parametrize("kind", list(KIND_CONFIGS))
def test_numpy_forward_equals_the_policy_over_a_sequence(kind):
    cfg = KIND_CONFIGS[kind]
    params = random_params(cfg, 2)  # biases non-zero, so a forgotten bias in the NumPy pass shows
    policy = make_policy(cfg)
    init_np, apply_np = numpy_policy(cfg, params)
    apply = stepper(policy)
    carry, carry_np = policy.init_carry(), init_np()
    for obs in _random_obs(np.random.default_rng(3), 12):
        carry, logits = apply(params, carry, jnp.asarray(obs))
        carry_np, logits_np = apply_np(carry_np, obs)
        np.testing.assert_allclose(np.asarray(logits), logits_np, rtol=1e-5, atol=1e-5)
    for a, b in zip(jax.tree_util.tree_leaves(carry), jax.tree_util.tree_leaves(carry_np)):
        np.testing.assert_allclose(np.asarray(a), b, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("kind", list(KIND_CONFIGS))
def test_packed_policy_equals_the_flax_module_over_a_sequence(kind):
    cfg = KIND_CONFIGS[kind]
    params = random_params(cfg, 6)
    fast, slow = stepper(make_policy(cfg)), stepper(flax_policy(cfg))
    carry_f = carry_s = make_policy(cfg).init_carry()
    for obs in _random_obs(np.random.default_rng(7), 12):
        carry_f, logits_f = fast(params, carry_f, jnp.asarray(obs))
        carry_s, logits_s = slow(params, carry_s, jnp.asarray(obs))
        np.testing.assert_allclose(np.asarray(logits_f), np.asarray(logits_s), rtol=1e-5, atol=1e-5)
    for a, b in zip(jax.tree_util.tree_leaves(carry_f), jax.tree_util.tree_leaves(carry_s)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5)


def test_mlp_is_memoryless_and_lstm_is_not():
    obs = _random_obs(np.random.default_rng(4), 2)
    for kind, memory in (("mlp", False), ("lstm", True)):
        cfg = KIND_CONFIGS[kind]
        params = random_params(cfg, 5)
        policy = make_policy(cfg)
        apply = stepper(policy)
        fresh = apply(params, policy.init_carry(), obs[1])[1]
        carry, _ = apply(params, policy.init_carry(), obs[0])
        after = apply(params, carry, obs[1])[1]
        assert np.allclose(fresh, after) != memory
    assert make_policy(KIND_CONFIGS["mlp"]).init_carry() == ()


def test_scaling_caps_ranges_and_maps_to_unit_intervals():
    obs = np.array([0, 1, 25, 50, 80, 300, 2, 3, math.pi, 250.0, 7], np.float32)
    linear = ModelConfig(range_cap=50.0, distance_cap=100.0, range_transform="linear", prev_encoding="index")
    want = np.array([0, 0.02, 0.5, 1, 1, 1, 0.04, 0.06, 1.0, 1.0, 1.0], np.float32)
    np.testing.assert_allclose(np.asarray(scale_obs(linear, jnp.asarray(obs))), want, rtol=1e-6)
    np.testing.assert_allclose(scale_obs_np(linear, obs), want, rtol=1e-6)
    log = dataclasses.replace(linear, range_transform="log", prev_encoding="angle")
    want = np.concatenate([np.log1p(np.minimum(obs[:8], 50.0)) / np.log1p(50.0), [1.0, 1.0, -0.25]]).astype(np.float32)
    np.testing.assert_allclose(np.asarray(scale_obs(log, jnp.asarray(obs))), want, rtol=1e-6)
    np.testing.assert_allclose(scale_obs_np(log, obs), want, rtol=1e-6)
    raw = dataclasses.replace(linear, scale_inputs=False)
    np.testing.assert_array_equal(np.asarray(scale_obs(raw, jnp.asarray(obs))), obs)


def test_prev_angle_encoding_puts_each_move_at_its_angle():
    cfg = ModelConfig(prev_encoding="angle")
    obs = np.zeros((8, 11), np.float32)
    obs[:, 10] = np.arange(8)
    got = scale_obs_np(cfg, obs)[:, 10] * math.pi
    want = np.arctan2(np.sin(np.arange(8) * math.pi / 4), np.cos(np.arange(8) * math.pi / 4))
    want[4] = math.pi  # W at +pi, the same end as atan2 of a goal due west
    np.testing.assert_allclose(got, want, atol=1e-6)
    np.testing.assert_allclose(np.arctan2(0.0, -1.0), math.pi)


def test_capped_ranges_give_identical_outputs_past_the_cap():
    cfg = ModelConfig(range_cap=50.0)
    params = random_params(cfg, 6)
    policy = make_policy(cfg)
    apply = stepper(policy)
    a = np.array([50, 1, 1, 1, 1, 1, 1, 1, 0.3, 10, 2], np.float32)
    b = a.copy()
    b[0] = 500.0
    la = apply(params, policy.init_carry(), a)[1]
    lb = apply(params, policy.init_carry(), b)[1]
    np.testing.assert_array_equal(np.asarray(la), np.asarray(lb))


def test_make_policy_is_cached_and_named():
    cfg = ModelConfig(kind="lstm-stack", name="deep3", stack_layers=3)
    assert make_policy(cfg) is make_policy(ModelConfig(kind="lstm-stack", name="deep3", stack_layers=3))
    assert make_policy(cfg).name == "deep3"
    assert len(make_policy(cfg).init_carry()) == 3


def test_policy_vmaps_over_agents():
    cfg = KIND_CONFIGS["lstm"]
    params = random_params(cfg, 7)
    policy = make_policy(cfg)
    obs = jnp.asarray(_random_obs(np.random.default_rng(8), 5))
    carry = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (5, *x.shape)), policy.init_carry())
    _, logits = jax.jit(jax.vmap(step_of(policy), in_axes=(None, 0, 0)))(params, carry, obs)
    assert logits.shape == (5, 8)
    single = stepper(policy)(params, policy.init_carry(), obs[3])[1]
    np.testing.assert_allclose(np.asarray(logits[3]), np.asarray(single), rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize(
    "change, word",
    [
        ({"kind": "transformer"}, "kind"),  # (gru is a kind since issue 10)
        ({"activation": "gelu"}, "activation"),
        ({"hidden": 0}, "hidden"),
        ({"kind": "lstm-stack", "stack_layers": 1}, "stack_layers"),
        ({"range_cap": 0.0}, "range_cap"),
        ({"mlp_hidden": (10, 0)}, "mlp_hidden"),
        ({"range_transform": "sqrt"}, "range_transform"),
        ({"prev_encoding": "onehot"}, "prev_encoding"),
    ],
)
def test_bad_model_config_names_the_field(change, word):
    with pytest.raises(ValueError, match=word):
        dataclasses.replace(ModelConfig(), **change).validate()


def test_prev_encoding_none_ignores_the_previous_action_input():
    cfg = ModelConfig(kind="lstm", prev_encoding="none")
    params = random_params(cfg, 8)
    policy = make_policy(cfg)
    obs = _random_obs(np.random.default_rng(9), 1)[0]
    other = obs.copy()
    other[10] = (obs[10] + 3) % 8
    _, a = policy.apply(params, policy.init_carry(), jnp.asarray(obs), NO_KEY)
    _, b = policy.apply(params, policy.init_carry(), jnp.asarray(other), NO_KEY)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    _, c = make_policy(ModelConfig(kind="lstm")).apply(params, policy.init_carry(), jnp.asarray(other), NO_KEY)
    assert not np.allclose(np.asarray(b), np.asarray(c))  # the default encoding does use it
    assert param_count(params) == 1256
