# A seconds-long DAgger run for the tests: tiny.yaml's data and one LSTM, then one DAgger round of 64 problems.
name: dagger-tiny
data:
  train_steps: 2048
  val_steps: 512
train:
  seq_len: 128
  batch_size: 4
  epochs: 2
  optimizer: adam
  learning_rate: 0.03
  checkpoint_every: 1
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
