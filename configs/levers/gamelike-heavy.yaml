# Lever 2 of issue 10: train on maps like the test maps. The paper's recipe (paper-lstm.yaml)
# on a generated mixture of the paper's maze/random kinds and three game-like kinds
# (jaxnav.maps.gamelike: rooms and doors, cellular-automaton caves, open areas with
# scattered obstacles), built once into the cache from the seed alone (nothing to download).
# This mix weights the game-like kinds 3:1 over maze/random: 16 training maps of 256x256
# (2 maze, 2 random, 4 of each game-like kind) and one validation map per kind.
# Twice Table I's training steps (204,800) and half the epochs (75), so the same number of updates.
# Measured (strict, held-apart Moving AI maps, 500 dao / 350 maze-8 / 350 random-25 problems):
# LSTM 32 / 17 / 29 %, MLP 73 / 21 / 33 %. With 4x steps and 38 epochs: LSTM 40 / 12 / 27 %,
# MLP 74 / 21 / 35 %. With Table I's 102,400 steps and 150 epochs: LSTM 34 / 17 / 31 %,
# MLP 61 / 18 / 29 %. On the default data: LSTM 16 / 8 / 25 %, MLP 16 / 12 / 31 %.
name: gamelike-heavy
data:
  mix: maze:2,random:2,rooms:4,caves:4,open:4
  mix_size: 256
  label: wastar
  train_steps: 204800  # 2x Table I
  val_steps: 10240
  max_path_length: 300
train:
  seq_len: 512
  batch_size: 4
  epochs: 75
  optimizer: adam
  learning_rate: 0.05
  schedule: cosine
  l1: 1.0e-5
models:
  - kind: lstm
  - kind: mlp
