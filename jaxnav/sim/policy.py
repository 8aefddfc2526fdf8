"""The one interface every agent is rolled out through.

A policy is static (hashable, no arrays); its parameters travel separately as a pytree,
so ``jit``/``vmap`` see the parameters and the carry, never ``self``.

- ``init_carry()`` -> the carry of one agent at the start of a path (any pytree; ``()``
  for memoryless agents such as the MLP or a scripted agent);
- ``apply(params, carry, obs, key)`` -> ``(carry, logits)`` for one agent and one step, with
  ``obs`` f32[11] the raw observation of :func:`jaxnav.sim.sensing.observe`, ``key`` this agent's
  PRNG key for this step (u32[2]; the rollout gives every agent its own key at every step,
  ``fold_in(fold_in(key, row), t)``; a deterministic policy ignores it) and ``logits`` f32[8] over the
  moves of :mod:`jaxnav.moves`. The move is chosen from the logits by the protocol's rule
  (:func:`jaxnav.sim.rules.choose_action`), so a *sampling* policy returns Gumbel-perturbed logits
  (:func:`sampling`): their (masked) argmax is a sample of the (masked) softmax.

Any scaling of the raw observation is part of ``apply`` (the model owns it), so the
dataset, the simulator and the NumPy reference all hand over the same raw inputs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from jaxnav.errors import InputError
from jaxnav.sim.rules import mask_own_moves

Params = Any
Carry = Any


@dataclasses.dataclass(frozen=True)
class Policy:
    """A named recurrent policy: ``init_carry`` and ``apply`` as described in the module doc."""

    name: str
    init_carry: Callable[[], Carry]
    apply: Callable[[Params, Carry, Any, Any], tuple[Carry, Any]]


def key_data(key, what: str):
    """u32[2]: ``key`` (one raw u32[2] PRNG key or one typed ``jax.random.key``, concrete or traced) as raw key data;
    anything else is a one-line :class:`~jaxnav.errors.InputError` naming ``what`` and the value."""
    dtype = getattr(key, "dtype", None)
    if dtype is not None and jnp.issubdtype(dtype, jax.dtypes.prng_key) and jnp.shape(key) == ():
        return jax.random.key_data(key)
    if dtype is None or dtype != jnp.uint32 or jnp.shape(key) != (2,):
        shown = f"{type(key).__name__} {key!r}" if dtype is None else f"{dtype}{list(jnp.shape(key))}"
        raise InputError(f"{what}: key must be one jax.random key (jax.random.key(seed) or PRNGKey(seed); vmap over "
                         f"environments for many), got {shown}")
    return key


def sampling(policy: Policy, temperature: float = 1.0) -> Policy:
    """``policy`` made stochastic: its logits / ``temperature`` plus Gumbel noise drawn from each step's key, so the
    protocol's (masked) argmax samples the (masked) softmax of the logits / temperature."""
    if not (float(temperature) > 0):
        raise ValueError(f"temperature must be positive, got {temperature}")

    def apply(params, carry, obs, key):
        carry, logits = policy.apply(params, carry, obs, key)
        noise = jax.random.gumbel(jax.random.fold_in(key, 1), jnp.shape(logits), jnp.float32)
        return carry, logits / jnp.float32(temperature) + noise

    return Policy(name=f"{policy.name}-sampling", init_carry=policy.init_carry, apply=apply)


def safe(policy: Policy, name: str | None = None) -> Policy:
    """``policy`` owning its safety: the logits it acts on have every move its own raw ``obs`` f32[11] proves
    illegal (range 0: :func:`jaxnav.sim.rules.own_legal`) at the masking rule's logit
    (:func:`jaxnav.sim.rules.mask_own_moves`), computed from its own inputs, never from the simulator's mask. Under
    either rule set it then never walks into a wall its ranges show; under the strict rules no move changes (the
    two masks are the same). ``name``: the new policy's name (default ``policy.name + "-safe"``)."""
    def apply(params, carry, obs, key):
        carry, logits = policy.apply(params, carry, obs, key)
        return carry, mask_own_moves(logits, obs)

    return Policy(name=f"{policy.name}-safe" if name is None else name, init_carry=policy.init_carry, apply=apply)


def restart_where(reset, init: Carry, carry: Carry) -> Carry:
    """``carry`` with every agent where ``reset`` (bool[*B]; ``[]`` for one agent) put back to ``init``.

    ``init`` is one agent's carry (``init_carry()``); the leaves of ``carry`` are ``[*B, ...]`` over the same
    agents: hidden states f32[*B, H], a memory agent's grids u8[*B, M, M].
    """
    reset = jnp.asarray(reset, bool)

    def put_back(c0, c):
        return jnp.where(reset.reshape(reset.shape + (1,) * jnp.ndim(c0)), c0, c)

    return jax.tree_util.tree_map(put_back, init, carry)
