# Lever 2 of issue 10: train on maps like the test maps. The paper's recipe (paper-lstm.yaml)
# on a generated mixture of the paper's maze/random kinds and three game-like kinds
# (jaxnav.maps.gamelike: rooms and doors, cellular-automaton caves, open areas with
# scattered obstacles), built once into the cache from the seed alone (nothing to download).
# This mix weights the game-like kinds 3:1 over maze/random: 16 training maps of 256x256
# (2 maze, 2 random, 4 of each game-like kind) and one validation map per kind.
# This preset trains one 64-cell LSTM (19,976 weights) instead of the paper's 12-cell one.
# Eight times Table I's training steps (819,200) and 19 epochs: about the same number of updates
# as Table I's 150. Measured (strict, held-apart Moving AI maps, 500 dao / 350 maze-8 /
# 350 random-25 problems): LSTM-64 82 / 32 / 51 %; with 4x steps and 38 epochs 76 / 31 / 54 %;
# 2x and 75: 71 / 30 / 43 %; Table I's 102,400 steps and 150 epochs 61 / 24 / 29 %; on the
# default data 16 / 10 / 31 %. 409 s to train here (2 loaded cores), maps and datasets included.
base: gamelike-heavy.yaml
name: gamelike-heavy-lstm64
data:
  train_steps: 819200  # 8x Table I
train:
  epochs: 19
models:
  - kind: lstm
    name: lstm64
    hidden: 64
