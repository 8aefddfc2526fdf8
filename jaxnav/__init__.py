"""jaxnav: batched online path planning on Moving AI grid maps, in JAX.

Layout (one concern per module):

- ``moves``      the eight moves, in the one fixed order used everywhere
- ``errors``     the user-facing error type and the CLI wrapper that prints it on one line
- ``cli``        the shared argument parser and value validators of every command
- ``fileio``     atomic file writes
- ``mapio``      Moving AI ``.map`` / ``.map.scen`` reading and writing
- ``generate``   seeded maze and random-map generators (the embedded default data); ``python -m jaxnav.generate``
- ``astar``      A* and goal distance fields on the host (NumPy + Numba); ``python -m jaxnav.astar``
- ``reference``  slow, obvious references used by the tests and as benchmark baselines
- ``sensing``    the eight proximity ranges and the 11-input observation
- ``cache``      the on-disk cache: keyed by map contents and settings, checksummed, atomic
- ``dataset``    Table I datasets (A* paths as one step stream), cached on disk; ``python -m jaxnav.dataset``
- ``bank``       many maps packed once on the device, scenarios as arrays
- ``env``        the functional environment: protocol, state, reset, step
- ``rollout``    batched online rollout of any recurrent policy (scan x vmap, sharded)
- ``models``     the paper's LSTM, its deep variants and the MLP, in Flax
- ``train``      the training loop and ``python -m jaxnav.train``
- ``evaluate``   the paper's online tests and ``python -m jaxnav.evaluate``
- ``diagnose``   teacher-forced diagnostics of a run on its validation stream; ``python -m jaxnav.diagnose``
- ``plots``      pictures: maps with paths, success-vs-length curves, training curves
"""

__version__ = "0.1.0"
