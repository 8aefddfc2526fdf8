# A seconds-long DAgger run for the tests: tiny.yaml's data and one LSTM, then one DAgger round of 64 problems.
base: tiny  # configs/tiny.yaml's data, then one LSTM and one DAgger round
name: dagger-tiny
train:
  epochs: 2
  loss: masked
dagger:
  rounds: 1
  problems: 64
  beta: 0.5
  teacher: dstar-lite
  epochs: 1
models:
  - kind: lstm
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
