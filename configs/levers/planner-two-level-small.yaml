# Issue 24: the planner agent at paper size with two levels of memory. planner-small.yaml (an 11-cell LSTM fed the
# field's relative neighbour distances, a learned prior gain: 1,461 weights) with a coarse level under its 32-cell
# window: 32 x 32 blocks of 8 cells (256 x 256 cells remembered: each block's known-blocked count and the distance the
# fine field last had for it), 2 coarse sweeps a step, the coarse field the fine field's border condition
# (jaxnav/agents/coarse.py). 13,712 bytes of state (4,488 fine + 9,224 coarse). The same for its device teacher.
base: planner-small  # configs/planner-small.yaml: the same data, recipe and DAgger rounds
name: planner-two-level-small
models:
  - kind: planner-lstm
    name: planner11
    hidden: 11
    field_prior: 4.0
    field_scale: 4.0
    safe_moves: true  # it never takes a move its own ranges show illegal (issue 26)
    window:
      size: 32
      sweeps: 4
      coarse:
        size: 32
        block: 8
        sweeps: 2
        wall_cost: 1.0
dagger:
  window:
    size: 32
    sweeps: 4
    coarse:
      size: 32
      block: 8
      sweeps: 2
      wall_cost: 1.0
