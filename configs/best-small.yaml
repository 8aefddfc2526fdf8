# Issue 10, target (a): the best agent of at most 1,640 weights measured here = dagger.yaml (1,496 weights):
# levers 1 (five extra inputs, masked loss), 2 (mixture B training maps) and 3 (DAgger, D* Lite teacher on the
# agent's own knowledge). Measured (strict, held-apart Moving AI maps, 500 dao / 350 maze-8 / 350 random-25
# problems): 86 / 20 / 34 %, above greedy (61 / 11 / 5 %) everywhere; the paper's 68 / 26 / 82 % is met on
# Dragon Age only. inputs-masked.yaml (no DAgger) keeps maze-8 at 27 % but has 79 / 25 % elsewhere.
# 756 s to train here (2 cores, load about 10).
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
models:
  - kind: lstm
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
dagger:
  rounds: 4
  problems: 1000
  beta: 0.5
  beta_decay: 0.5
  teacher: dstar-lite
  epochs: 10
  learning_rate: 0.01
