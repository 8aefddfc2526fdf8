# Lever 3's counterexample: dagger.yaml with the teacher `field` (the optimal move of the full map's distance
# field, which knows walls the agent never sensed). Measured (strict, held-apart Moving AI maps, 500 dao /
# 350 maze-8 / 350 random-25 problems): 73 / 14 / 7 % (before DAgger: 79 / 27 / 25 %). Agent success on the
# round's training problems fell 49.7, 42.1, 37.6, 35.5 %. 586 s here (load about 10).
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
