# Issue 10, target (a): the best agent of at most 1,640 weights measured here = memory-small.yaml (1,472 weights):
# levers 1 (five extra inputs, masked loss), 2 (mixture B training maps), 3 (DAgger, D* Lite teacher on the
# agent's own knowledge) and 4 (the map memory: a 3x3 crop of known-free / known-blocked / visits / goal cells of
# a goal-centred 32x32 memory in the carry, 3,072 bytes of state per agent, read by a 6-cell LSTM).
# Before the memory agent this preset was dagger.yaml (1,496 weights, 86 / 20 / 34 %); see the README table.
name: best-small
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
  align_paths: true  # no path cut by a sequence start
models:
  - kind: memory-lstm
    name: memory6
    hidden: 6
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
    memory:
      grid: 32
      crop: 3
      radius: 5
      visit_cap: 4
      goal_channel: true
dagger:
  rounds: 2
  problems: 1000
  beta: 0.5
  beta_decay: 0.5
  teacher: dstar-lite
  epochs: 10
  learning_rate: 0.01
