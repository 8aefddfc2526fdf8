# Lever 1 of issue 10: inputs and loss. The paper's 12-cell LSTM on mixture B of gamelike-heavy.yaml
# (maze:2,random:2,rooms:4,caves:4,open:4; Table I's 102,400 steps, 150 epochs) with five more inputs
# (sin/cos of the goal angle, sin/cos of the goal angle relative to the previous move, d / (d + 20))
# and the cross-entropy over the legal moves only (train.loss: masked). 1,496 weights.
# Measured (strict, held-apart Moving AI maps, 500 dao / 350 maze-8 / 350 random-25 problems): 79 / 27 / 25 %
# (the same data without lever 1: 34 / 17 / 31 %). Val accuracy 94.8 % (masked). 80 s here (load about 5).
name: inputs-masked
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
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
