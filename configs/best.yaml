# Issue 10, target (b): the best learned agent of any size measured here (see README "What each lever adds").
# A 64-cell LSTM (21,256 weights with the extra inputs) on mixture B with 8x Table I's steps
# (gamelike-heavy-lstm64.yaml), the extra inputs and the masked loss (lever 1), then DAgger with the
# online teacher (lever 3).
name: best
data:
  mix: maze:2,random:2,rooms:4,caves:4,open:4
  mix_size: 256
  label: wastar
  train_steps: 819200  # 8x Table I
  val_steps: 10240
  max_path_length: 300
train:
  seq_len: 512
  batch_size: 4
  epochs: 19
  optimizer: adam
  learning_rate: 0.05
  schedule: cosine
  l1: 1.0e-5
  loss: masked
models:
  - kind: lstm
    name: lstm64
    hidden: 64
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
dagger:
  rounds: 0
