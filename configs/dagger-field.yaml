# Lever 3 of issue 10: DAgger on top of inputs-masked.yaml (levers 1 and 2). The paper's 12-cell LSTM
# on mixture B of gamelike-heavy.yaml (maze:2,random:2,rooms:4,caves:4,open:4; Table I's 102,400 steps, 150 epochs) with five more inputs
# (sin/cos of the goal angle, sin/cos of the goal angle relative to the previous move, d / (d + 20))
# and the cross-entropy over the legal moves only (train.loss: masked). 1,496 weights.
# Then 4 DAgger rounds (jaxnav.training.dagger): 1000 training-map problems a round, the teacher D* Lite's
# replanning-A* twin on the agent's own knowledge map, beta 0.5 halving each round, 10 epochs a round.
name: dagger-field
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
dagger:
  rounds: 4
  problems: 1000
  beta: 0.5
  beta_decay: 0.5
  teacher: field
  epochs: 10
  learning_rate: 0.01
