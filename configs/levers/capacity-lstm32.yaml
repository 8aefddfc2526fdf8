# Lever 4: a 32-cell LSTM with the five extra inputs on inputs-masked.yaml's data and masked loss.
base: inputs-masked.yaml
name: capacity-lstm32
models:
  - kind: lstm
    name: lstm32
    hidden: 32
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
