"""The agents by name: the one registry from a name to the agent it builds, for the library (``jaxnav.rollout``),
the evaluation (``--agents``) and the commands alike.

- the classic online planners (the kernels of :data:`jaxnav.planning.online.PLANNERS`: greedy, bug2, lrta,
  dstar-lite, replan-astar and the tie-settling twins), run on the host one problem per thread: a
  :class:`PlannerAgent`;
- the device planner ``window-field-mM-kK``: the free-space planner on an M-cell knowledge window with K sweeps a
  step (:func:`jaxnav.agents.field.field_policy`, the device teacher), and ``window-field-mM-kK-cCxBkSwW`` the same
  over a coarse level of C x C blocks of B cells, S sweeps a step, wall cost W (:mod:`jaxnav.agents.coarse`): a
  ``(Policy, params)`` pair, batched like a trained agent.

:func:`build_agent` builds the agent of a name (None for a name it does not know: each caller's one-line error
lists :func:`agent_names`); trained models come from a run folder (:func:`jaxnav.load_agent`).
"""

from __future__ import annotations

import dataclasses
import re

from jaxnav.errors import ConfigError

# the device planner (jaxnav.agents.field.field_policy), with an optional coarse level (jaxnav.agents.field.field_name)
WINDOW_FIELD = re.compile(r"window-field-m(\d+)-k(\d+)(?:-c(\d+)x(\d+)k(\d+)w(\d+(?:\.\d+)?))?")
WINDOW_FIELD_NAME = "window-field-mM-kK"  # the device planner's family as the lists of names spell it


@dataclasses.dataclass(frozen=True)
class PlannerAgent:
    """A classic online planner of :data:`jaxnav.planning.online.PLANNERS`, run on the host by its name."""

    name: str


def planner_names() -> tuple[str, ...]:
    """The classic online planners' names, in the order of :data:`jaxnav.planning.online.PLANNERS`."""
    from jaxnav.planning.online import PLANNERS  # Numba: loaded on first use

    return tuple(PLANNERS)


def agent_names() -> tuple[str, ...]:
    """Every name :func:`build_agent` accepts: the classic planners, then the device planner's family
    (``window-field-mM-kK``, optionally ``-cCxBkSwW``)."""
    return (*planner_names(), WINDOW_FIELD_NAME)


def window_field_agent(name: str):
    """``(Policy, {})`` of a name ``window-field-mM-kK``: the free-space planner on an M-cell knowledge window with K
    sweeps a step (:func:`jaxnav.agents.field.field_policy`, the device teacher), batched like a trained agent, or
    ``window-field-mM-kK-cCxBkSwW`` the same over a coarse level (:mod:`jaxnav.agents.coarse`); None for another
    name. A bad setting is a one-line :class:`ConfigError` naming it."""
    match = WINDOW_FIELD.fullmatch(name)
    if match is None:
        return None
    from jaxnav.agents.coarse import CoarseConfig
    from jaxnav.agents.field import field_policy
    from jaxnav.agents.window import WindowConfig

    coarse = CoarseConfig()
    if match.group(3) is not None:
        coarse = CoarseConfig(size=int(match.group(3)), block=int(match.group(4)), sweeps=int(match.group(5)),
                              wall_cost=float(match.group(6)))
    try:
        return field_policy(WindowConfig(size=int(match.group(1)), sweeps=int(match.group(2)), coarse=coarse)), {}
    except ConfigError as err:
        raise ConfigError(f"agent {name!r}: {err}") from None


def build_agent(name: str):
    """The agent named ``name``: a :class:`PlannerAgent` (a classic planner), ``(Policy, params)`` (the device
    planner, :func:`window_field_agent`), or None (a name of neither: see :func:`agent_names`)."""
    if WINDOW_FIELD.fullmatch(name):
        return window_field_agent(name)
    if name in planner_names():
        return PlannerAgent(name)
    return None


__all__ = ["WINDOW_FIELD", "WINDOW_FIELD_NAME", "PlannerAgent", "agent_names", "build_agent", "planner_names",
           "window_field_agent"]
