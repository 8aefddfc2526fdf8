# Issue 18: the planner agent with a 64-cell window (configs/planner.yaml until the 128-cell window replaced it).
# A 32-cell LSTM fed, beside the 11 inputs, the free-space field's relative neighbour distances (8 inputs) from a 64-cell knowledge window in its carry (4 sweeps a step, 17,928
# bytes of state), and a learned prior gain on them: 6,921 weights. planner-small.yaml's data and recipe (mixture B,
# 1x Table I's steps, the masked loss, whole paths per sequence), then DAgger rounds with the device teacher on the
# same 64-cell window (a coin per step).
base: planner-small  # configs/planner-small.yaml
name: planner-m64
models:
  - kind: planner-lstm
    name: planner32
    hidden: 32
    field_prior: 4.0
    field_scale: 4.0
    safe_moves: true  # it never takes a move its own ranges show illegal (issue 26)
    window:
      size: 64
      sweeps: 4
dagger:
  window:
    size: 64
    sweeps: 4
