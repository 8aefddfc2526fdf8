# Issue 18, target (a): the planner agent at paper size. An 11-cell LSTM fed, beside the 11 inputs, the free-space
# field's relative neighbour distances (8 inputs) from a 32-cell knowledge window in its carry (4 sweeps a step,
# 4,488 bytes of state), and a learned prior gain on them (logits - gain * features): 1,461 weights. Mixture B at
# 1x Table I's steps with the masked loss (inputs-masked.yaml's data and recipe, whole paths per sequence), then
# DAgger rounds with the device teacher (the free-space planner on the same 32-cell window, a coin per step).
base: inputs-masked  # configs/levers/inputs-masked.yaml
name: planner-small
train:
  align_paths: true  # no path cut by a sequence start: the window is emptied only at path starts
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
dagger:
  rounds: 3
  problems: 1000
  beta: 0.5
  beta_decay: 0.5
  teacher: window
  mixing: step
  window:
    size: 32
    sweeps: 4
  epochs: 5
  learning_rate: 0.005
