"""The one optimizer builder (jaxnav.training.optim): every trainer's spec gives the optax calls it made by hand."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from jaxnav.errors import JaxnavError
from jaxnav.training import optim


def _run(opt, steps: int = 4):
    """(parameters, optimizer state) after ``steps`` updates of ``opt`` with fixed pseudo-random gradients."""
    params = {"dense": {"w": jnp.linspace(-1.0, 1.0, 6).reshape(2, 3), "b": jnp.ones(3)}}
    state = opt.init(params)
    for i in range(steps):
        grads = jax.tree_util.tree_map(lambda a, i=i: jax.random.normal(jax.random.key(i), a.shape) * 3.0, params)
        upd, state = opt.update(grads, state, params)
        params = optax.apply_updates(params, upd)
    return params, state


def _same(a, b) -> bool:
    """The same pytree structure (so checkpoints of one restore into the other) and bitwise the same leaves."""
    return (jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)
            and all(np.array_equal(np.asarray(x), np.asarray(y))
                    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b))))


def _by_hand(spec: optim.OptimizerSpec, by_hand) -> bool:
    return _same(_run(optim.make_optimizer(spec)), _run(by_hand))


def test_supervised_and_dagger_optimizers_are_the_ones_written_by_hand():
    from jaxnav.training.config import DaggerConfig, TrainConfig
    from jaxnav.training.trainer import dagger_optimizer_spec, optimizer_spec

    cases = [
        (TrainConfig(optimizer="adam", learning_rate=0.05, schedule="cosine"),
         optax.adam(optax.cosine_decay_schedule(0.05, 7))),
        (TrainConfig(optimizer="adam", learning_rate=0.05, schedule="constant", adadelta_eps=1e-3),
         optax.adam(0.05)),  # adadelta_eps: not Adam's
        (TrainConfig(optimizer="adadelta", learning_rate=0.1, rho=0.9, schedule="constant", adadelta_eps=1e-4),
         optax.adadelta(0.1, rho=0.9, eps=1e-4)),
    ]
    for t, by_hand in cases:
        assert _by_hand(optimizer_spec(t, 7), by_hand), t
    assert not _by_hand(optimizer_spec(cases[0][0], 7), optax.adam(0.05))  # the check can fail
    t = TrainConfig(optimizer="adadelta", learning_rate=0.1, adadelta_eps=1e-3)  # a round is Adam whatever train says
    assert _by_hand(dagger_optimizer_spec(t, DaggerConfig(learning_rate=0.02), 7),
                    optax.adam(optax.cosine_decay_schedule(0.02, 7)))


def test_ppo_optimizer_is_clipping_then_adam_eps_1e5_annealed_linearly():
    from jaxnav.training import ppo

    s = ppo.PPOSettings(num_updates=3, update_epochs=2, num_minibatches=2, learning_rate=0.01, max_grad_norm=0.5)
    by_hand = optax.chain(optax.clip_by_global_norm(0.5), optax.adam(optax.linear_schedule(0.01, 0.0, 12), eps=1e-5))
    assert _by_hand(ppo.optimizer_spec(s), by_hand)
    s = ppo.PPOSettings(anneal_lr=False, max_grad_norm=2.0)
    assert _by_hand(ppo.optimizer_spec(s), optax.chain(optax.clip_by_global_norm(2.0), optax.adam(3e-3, eps=1e-5)))
    s = dataclasses.replace(s, max_grad_norm=100.0)  # the clipping is there: a larger bound changes the updates
    assert not _by_hand(ppo.optimizer_spec(s), optax.chain(optax.clip_by_global_norm(2.0), optax.adam(3e-3, eps=1e-5)))


def test_robot_optimizer_decays_only_weights_like_adamw_by_hand():
    from jaxnav.robot import config as C
    from jaxnav.robot.training import optimizer_spec, weight_matrices

    cfg = C.TrainConfig(learning_rate=0.02, weight_decay=0.1, schedule="cosine")
    by_hand = optax.adamw(optax.cosine_decay_schedule(0.02, 9), weight_decay=0.1, mask=weight_matrices)
    assert _by_hand(optimizer_spec(cfg, 9), by_hand)
    ada = C.TrainConfig(optimizer="adadelta", learning_rate=0.1, rho=0.95, weight_decay=0.1)  # no decay in adadelta
    assert _by_hand(optimizer_spec(ada, 9), optax.adadelta(0.1, rho=0.95))


def test_field_fit_optimizer_is_plain_adam():
    from jaxnav.training import fit
    from jaxnav.training.config import FitConfig

    assert _by_hand(fit.optimizer_spec(FitConfig(learning_rate=0.2)), optax.adam(0.2))


def test_bad_optimizer_names_it():
    with pytest.raises(JaxnavError, match="optimizer = 'sgd'"):
        optim.make_optimizer(optim.OptimizerSpec("sgd", 0.1))
    with pytest.raises(JaxnavError, match="schedule = 'step'"):
        optim.make_optimizer(optim.OptimizerSpec("adam", 0.1, schedule="step"))
