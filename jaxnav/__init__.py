"""jaxnav: batched online path planning on Moving AI grid maps, in JAX.

Layout (one room per concern; a room imports only rooms above it in this list, see
``docs/architecture.md`` and ``tests/test_layers.py``):

- core        ``moves`` (the eight moves and the legal-move rule), ``errors``, ``fileio``, ``cli``, ``progress``
- ground truth ``planning.optimal``: A*, distance fields, optimal moves (the maps' generator needs them)
- ``maps``        Moving AI file IO (``mapio``) and the seeded generators (``generate``)
- ``sim``         the JAX simulator: ranges and observation (``sensing``), the map bank, the environment, the
  agent interface (``policy``), the rollout
- ``planning``    the classic online planners
- ``data``        the on-disk cache and the Table I datasets
- ``agents``      the networks (one layer description); ``agents.policy`` re-exports ``sim.policy``
- ``robot``       the robot simulator
- ``training``    the one config loader (``presets``) and the typed configs, the one host loop (``harness``), the
  supervised, DAgger and PPO programs, checkpoints, the run folder (``runs``)
- ``reporting``   statistics, Markdown/JSON tables, pictures
- ``evaluation``  problems, solvers and timers, experiments, diagnostics
- commands    ``python -m jaxnav.train`` / ``evaluate`` / ``astar`` / ``generate`` / ``dataset`` / ``diagnose``
- ``reference``   slow, obvious twins of every fast path (tests and benchmark baselines)
"""

__version__ = "0.1.0"
