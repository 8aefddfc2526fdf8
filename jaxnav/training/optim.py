"""The one optimizer builder: every trainer (supervised, DAgger, PPO, field-fit, robot) describes its optimizer as
an :class:`OptimizerSpec` of plain values and builds it with :func:`make_optimizer`.

Each trainer's spec: :func:`jaxnav.training.trainer.optimizer_spec` (the supervised epochs),
:func:`jaxnav.training.trainer.dagger_optimizer_spec` (a DAgger round), :func:`jaxnav.training.ppo.optimizer_spec`,
:func:`jaxnav.training.fit.optimizer_spec` and :func:`jaxnav.robot.training.optimizer_spec`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import optax

from jaxnav.errors import ConfigError

OPTIMIZERS = ("adam", "adadelta")
SCHEDULES = ("constant", "cosine", "linear")


@dataclasses.dataclass(frozen=True)
class OptimizerSpec:
    """Plain values that define an optax optimizer (hashable: programs may be cached on them)."""

    name: str  # adam | adadelta
    learning_rate: float
    schedule: str = "constant"  # constant | cosine (to 0 over total_updates) | linear (to 0 over total_updates)
    total_updates: int = 1  # updates the schedule spans
    rho: float = 0.95  # adadelta's decay
    eps: float | None = None  # the optimizer's epsilon; None: optax's default for it
    weight_decay: float = 0.0  # adam only, > 0: decoupled weight decay (AdamW) on the leaves decay_mask selects
    decay_mask: Callable | None = None  # params -> bool pytree (None: every leaf)
    clip_norm: float | None = None  # clip the gradient's global norm first


def make_optimizer(spec: OptimizerSpec) -> optax.GradientTransformation:
    """The optax optimizer of ``spec``: ``optax.adam`` / ``adamw`` / ``adadelta`` with the schedule as its rate,
    behind ``optax.clip_by_global_norm`` (in an ``optax.chain``) when ``clip_norm`` is set."""
    lr = spec.learning_rate
    if spec.schedule == "cosine":
        lr = optax.cosine_decay_schedule(spec.learning_rate, max(int(spec.total_updates), 1))
    elif spec.schedule == "linear":
        lr = optax.linear_schedule(spec.learning_rate, 0.0, int(spec.total_updates))
    elif spec.schedule != "constant":
        raise ConfigError(f"schedule = {spec.schedule!r}: one of {', '.join(SCHEDULES)}")
    eps = {} if spec.eps is None else {"eps": spec.eps}
    if spec.name == "adadelta":
        opt = optax.adadelta(learning_rate=lr, rho=spec.rho, **eps)
    elif spec.name == "adam" and spec.weight_decay > 0:
        opt = optax.adamw(lr, weight_decay=spec.weight_decay, mask=spec.decay_mask, **eps)
    elif spec.name == "adam":
        opt = optax.adam(learning_rate=lr, **eps)
    else:
        raise ConfigError(f"optimizer = {spec.name!r}: one of {', '.join(OPTIMIZERS)}")
    if spec.clip_norm is not None:
        opt = optax.chain(optax.clip_by_global_norm(spec.clip_norm), opt)
    return opt
