# Lever 4: a 32-cell LSTM with the five extra inputs on inputs-masked.yaml's data and masked loss.
name: capacity-lstm32
data:
  mix: maze:2,random:2,rooms:4,caves:4,open:4
  mix_size: 256
  label: wastar
  train_steps: 102400
  val_steps: 10240
  max_path_length: 300
train:
  seq_len: 512
  batch_size: 4
  epochs: 150
  optimizer: adam
  learning_rate: 0.05
  schedule: cosine
  l1: 1.0e-5
  loss: masked
models:
  - kind: lstm
    name: lstm32
    hidden: 32
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
