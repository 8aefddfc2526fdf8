"""Slow, obvious references: the ground the fast paths are tested against.

Nothing here is fast on purpose. The tests compare every fast path with one of these, and the benchmarks use them as
baselines. The package's own code never imports them (``tests/test_layers.py``: this is the top layer). Import
from the module of the concern; this file re-exports nothing.

- ``paths``     the ray walk (``ray_walk_ranges``), ``octile_heuristic``, plain-Python heapq A* (``astar_python``),
  the terrain Dijkstra on a map's characters (``terrain_dijkstra``)
- ``rollout``   the one-at-a-time NumPy rollout (``ReferenceEpisode``, ``rollout_one``, ``rollout_reference``) and
  its observation and budget (``_observe_np``, ``_budget_np``)
- ``networks``  the networks in NumPy (``_dense_np``, ``_lstm_np``, ``_gru_np``) and ``numpy_policy``
- ``memory``    the map memory's twin (``NumpyMemory``, ``memory_offset_np``, ``memory_facts_np``)
- ``window``    the knowledge window, its coarse level and the field planner (``NumpyWindow``, ``_leaving_bits``,
  ``NumpyCoarse``, ``NumpyFieldPlanner``)
- ``maps``      the 4-connected component count (``bfs_component_count``)
"""
