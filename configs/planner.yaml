# Issue 18, target (b): the best planner agent. configs/levers/planner-m64.yaml (a 32-cell LSTM fed, beside the 11
# inputs, the free-space field's relative neighbour distances and a learned prior gain on them: 6,921 weights) with a
# 128-cell knowledge window and 8 sweeps a step (71,944 bytes of state, 70.3 kB; 96.3 kB before the bit rows of 2026-12-25), for the agent and for its device teacher.
# Chosen on the dev half of the shared maps: the free-space planner on a 128-cell window with 8 sweeps was at D* Lite
# there (docs/planner.md), where 64 cells and 4 sweeps were 2 and 0 points below it on Dragon Age and maze-8.
base: planner-m64  # configs/levers/planner-m64.yaml: the same data, model, training and DAgger rounds, but the window
name: planner
models:
  - kind: planner-lstm
    name: planner32
    hidden: 32
    field_prior: 4.0
    field_scale: 4.0
    safe_moves: true  # it never takes a move its own ranges show illegal (issue 26)
    window:
      size: 128
      sweeps: 8
dagger:
  window:
    size: 128
    sweeps: 8
