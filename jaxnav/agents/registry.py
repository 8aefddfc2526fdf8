"""The agents by name: the one registry from a name to the agent it builds, for the library (``jaxnav.rollout``),
the evaluation (``--agents``) and the commands alike.

- the classic online planners (the kernels of :data:`jaxnav.planning.online.PLANNERS`: greedy, bug2, lrta,
  dstar-lite, replan-astar and the tie-settling twins), run on the host one problem per thread: an
  :class:`Agent` with no policy (:attr:`Agent.on_host`);
- the device planner ``window-field-mM-kK``: the free-space planner on an M-cell knowledge window with K sweeps a
  step (:func:`jaxnav.agents.field.field_policy`, the device teacher), and ``window-field-mM-kK-cCxBkSwW`` the same
  over a coarse level of C x C blocks of B cells, S sweeps a step, wall cost W (:mod:`jaxnav.agents.coarse`): an
  :class:`Agent` with its policy and no parameters, batched like a trained agent.

:class:`Agent` is the one shape of an agent everywhere (the front door, the evaluation, a run folder's models):
a name, and either a :class:`~jaxnav.sim.policy.Policy` with its parameters (rolled out batched on the device) or
none (a classic planner, run on the host by its name). :func:`build_agent` builds the agent of a name (None for
a name it does not know: each caller's one-line error lists :func:`agent_names`); trained models come from a run
folder (:func:`jaxnav.training.runs.load_run`, :func:`jaxnav.load_agent`).
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any

from jaxnav.errors import ConfigError
from jaxnav.sim.gymnax_env import Observation
from jaxnav.sim.policy import Policy, sampling
from jaxnav.sim.rules import choose_action

# the device planner (jaxnav.agents.field.field_policy), with an optional coarse level (jaxnav.agents.field.field_name)
WINDOW_FIELD = re.compile(r"window-field-m(\d+)-k(\d+)(?:-c(\d+)x(\d+)k(\d+)w(\d+(?:\.\d+)?))?")
WINDOW_FIELD_NAME = "window-field-mM-kK"  # the device planner's family as the lists of names spell it


@dataclasses.dataclass(frozen=True, eq=False)
class Agent:
    """An agent by name: a :class:`~jaxnav.sim.policy.Policy` (static) with its parameters (a pytree), rolled out
    batched on the device, or -- ``policy`` None -- a classic online planner of
    :data:`jaxnav.planning.online.PLANNERS`, run on the host by its name. ``run``: the run folder it came from."""

    name: str
    policy: Policy | None = None
    params: Any = None
    run: Path | None = None

    @property
    def on_host(self) -> bool:
        """Whether this is a classic planner run on the host (no policy)."""
        return self.policy is None

    def __eq__(self, other) -> bool:
        """Host planners are equal by name; device agents by policy (static, hashable) and the same params object."""
        if not isinstance(other, Agent):
            return NotImplemented
        return (self.name == other.name and self.policy == other.policy and self.params is other.params
                and self.run == other.run)

    __hash__ = None

    def _policy(self) -> Policy:
        if self.policy is None:
            raise ConfigError(f"agent {self.name!r} is a classic planner run on the host: it has no policy to step")
        return self.policy

    def init_carry(self):
        """The carry of one agent at the start of a path."""
        return self._policy().init_carry()

    def act(self, params, carry, obs, key, action_mask=None, move_rule: str = "masked"):
        """``(carry, action i32[])``: one step of ONE agent (vmap it). ``obs``: f32[11] or an
        :class:`~jaxnav.sim.gymnax_env.Observation`; the move is the most probable legal one (``action_mask``
        bool[8], default the observation's mask, else "range > 0") or, with ``move_rule="argmax"``, the most
        probable one."""
        if isinstance(obs, Observation):
            obs, action_mask = obs.vector, obs.action_mask if action_mask is None else action_mask
        carry, logits = self._policy().apply(params, carry, obs, key)
        legal = obs[:8] > 0 if action_mask is None else action_mask
        return carry, choose_action(logits, legal, move_rule)

    def sampling(self, temperature: float = 1.0) -> Agent:
        """This agent choosing by sampling its softmax (logits / temperature) instead of taking the argmax."""
        return dataclasses.replace(self, name=f"{self.name}-sampling", policy=sampling(self._policy(), temperature))


def planner_names() -> tuple[str, ...]:
    """The classic online planners' names, in the order of :data:`jaxnav.planning.online.PLANNERS`."""
    from jaxnav.planning.online import PLANNERS  # Numba: loaded on first use

    return tuple(PLANNERS)


def agent_names() -> tuple[str, ...]:
    """Every name :func:`build_agent` accepts: the classic planners, then the device planner's family
    (``window-field-mM-kK``, optionally ``-cCxBkSwW``)."""
    return (*planner_names(), WINDOW_FIELD_NAME)


def window_field_agent(name: str) -> Agent | None:
    """The :class:`Agent` (its policy, no parameters) of a name ``window-field-mM-kK``: the free-space planner on
    an M-cell knowledge window with K sweeps a step (:func:`jaxnav.agents.field.field_policy`, the device teacher),
    batched like a trained agent, or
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
        policy = field_policy(WindowConfig(size=int(match.group(1)), sweeps=int(match.group(2)), coarse=coarse))
    except ConfigError as err:
        raise ConfigError(f"agent {name!r}: {err}") from None
    return Agent(name, policy, {})


def build_agent(name: str) -> Agent | None:
    """The :class:`Agent` named ``name``: a classic planner (on the host), the device planner
    (:func:`window_field_agent`), or None (a name of neither: see :func:`agent_names`)."""
    if WINDOW_FIELD.fullmatch(name):
        return window_field_agent(name)
    if name in planner_names():
        return Agent(name)
    return None


__all__ = ["WINDOW_FIELD", "WINDOW_FIELD_NAME", "Agent", "agent_names", "build_agent", "planner_names",
           "window_field_agent"]
