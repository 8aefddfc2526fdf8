# Lever 3 of issue 10: DAgger on top of inputs-masked.yaml (levers 1 and 2): the paper's 12-cell LSTM with five
# extra inputs and the masked loss (1,496 weights) on mixture B (gamelike-heavy.yaml's maps), then 4 DAgger rounds
# (jaxnav.training.dagger): 1000 training-map problems a round, labelled by D* Lite run on the agent's own
# knowledge map along the agent's own walk (jaxnav.planning.teacher), beta 0.5 halving each round (a coin per
# problem: the teacher or the agent walks it), 10 epochs a round.
# Measured (strict, held-apart Moving AI maps, 500 dao / 350 maze-8 / 350 random-25 problems): 86 / 20 / 34 %
# (inputs-masked alone: 79 / 27 / 25 %). Val accuracy 77.9 % (the val labels are the full-map teacher's).
# Agent success on the round's training problems: 49.7, 40.3, 46.8, 50.6 %. 756 s here (load about 10).
name: dagger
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
