# Issue 10, lever 4: the memory agent (jaxnav.agents.memory). A 64-cell LSTM fed, beside best.yaml's inputs
# (the 11 scaled inputs, goal-sincos, goal-rel-prev, distance-bounded), a 7x7 egocentric crop of a map memory
# kept in its carry: known-free, known-blocked (what its own ranges proved, rays recorded 5 cells out) and
# visit counts (min(n, 4) / 4), 147 more inputs. The memory is state, not weights: a goal-centred toroidal
# 32x32 grid of three u8 channels, 3,072 bytes per agent. Same data as best.yaml (mixture B, 8x Table I's
# steps), 10 epochs instead of 19 (each update costs about 1.5x: the crop features are a scan over the
# sequence), then 2 DAgger rounds with the D* Lite teacher as in best.yaml.
name: memory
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
  epochs: 10
  optimizer: adam
  learning_rate: 0.05
  schedule: cosine
  l1: 1.0e-5
  loss: masked
models:
  - kind: memory-lstm
    name: memory64
    hidden: 64
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
    memory:
      grid: 32
      crop: 7
      radius: 5
      visit_cap: 4
dagger:
  rounds: 2
  problems: 1000
  beta: 0.5
  beta_decay: 0.5
  teacher: dstar-lite
  epochs: 3
  learning_rate: 0.005
