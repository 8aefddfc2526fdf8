"""jaxnav: batched online path planning on Moving AI grid maps, in JAX.

The front door (:mod:`jaxnav.api`)::

    env, params = jaxnav.make()                        # gymnax-style environment
    agent = jaxnav.load_agent("runs/quick")            # a trained agent of any run folder
    probs = jaxnav.problems(grid, starts, goals)       # problems on your NumPy map, A* solved
    result = jaxnav.rollout(agent, probs)              # or jaxnav.rollout("dstar-lite", probs)
    jaxnav.agent_names()                               # the planners rollout takes by name
    jaxnav.plot_paths(probs, result)
    jaxnav.ablation_table([jaxnav.Stage("+ network", "planner11", ("runs/s0", "runs/s1"))])   # evaluated runs, a table

Layout (one room per concern; a room imports only rooms above it in this list, see
``docs/architecture.md`` and ``tests/test_layers.py``):

- core        ``moves`` (the eight moves and the legal-move rule), ``errors``, ``fileio``, ``cli``, ``progress``
- ground truth ``planning.optimal``: A*, distance fields, optimal moves (the maps' generator needs them)
- ``maps``        Moving AI file IO (``mapio``) and the seeded generators (``generators``)
- ``sim``         the JAX simulator: ranges and observation (``sensing``), the map bank, the step rules (``rules``),
  the gymnax-style environment (``gymnax_env``, ``spaces``), the agent interface (``policy``), the rollout, and
  ``outcome``: THE per-problem record (``jaxnav.Outcome``) of the rollout, the planners and the evaluation
- ``planning``    the classic online planners
- ``data``        the on-disk cache and the Table I datasets
- ``agents``      the networks (one layer description), the knowledge window and its field, the agents by name
  (``registry``)
- ``training``    the one config loader (``presets``) and the typed configs, the one host loop (``harness``), the
  supervised, DAgger and PPO programs, checkpoints, the run folder (``runs``)
- ``reporting``   statistics, Markdown/JSON tables, pictures
- ``evaluation``  problems, solvers and timers, experiments, diagnostics
- ``robot``       the laser-scanner robot
- front door  ``api``: make, load_agent, problems, rollout, plot_paths, agent_names, ablation_table (re-exported here,
  imported lazily)
- commands    ``python -m jaxnav.train`` / ``evaluate`` / ``astar`` / ``generate`` / ``dataset`` / ``diagnose`` /
  ``ablation``
- ``testing``     slow, obvious twins of every fast path (tests and benchmark baselines), split by concern
"""

from __future__ import annotations

__version__ = "0.1.0"

_FRONT_DOOR = ("Agent", "Observation", "Outcome", "Problems", "Protocol", "Stage", "ablation_table", "agent_names",
               "load_agent", "make", "plot_paths", "problems", "rollout")
__all__ = [*_FRONT_DOOR, "__version__"]


def __getattr__(name: str):
    """The front door's names, imported on first use (so ``python -m jaxnav.astar`` does not load JAX)."""
    if name in _FRONT_DOOR:
        from jaxnav import api

        return getattr(api, name)
    raise AttributeError(f"module 'jaxnav' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_FRONT_DOOR])
