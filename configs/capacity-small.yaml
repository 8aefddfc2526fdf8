# Levers 1 and 4 at paper size: the 12-cell LSTM with the previous move one-hot instead (1,640 weights) and a
# 14-cell GRU with the five extra inputs, both on inputs-masked.yaml's data and masked loss.
name: capacity-small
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
    name: lstm-onehot
    extra_inputs: [prev-onehot]
  - kind: gru
    name: gru14
    hidden: 14
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
