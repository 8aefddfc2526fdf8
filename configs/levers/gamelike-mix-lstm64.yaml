# Lever 2 of issue 10: train on maps like the test maps. The paper's recipe (paper-lstm.yaml)
# on a generated mixture of the paper's maze/random kinds and three game-like kinds
# (jaxnav.maps.gamelike: rooms and doors, cellular-automaton caves, open areas with
# scattered obstacles), two 256x256 training maps of each kind and one validation map per
# kind, built once into the cache from the seed alone (nothing to download).
# This preset trains one 64-cell LSTM (19,976 weights) instead of the paper's 12-cell one.
# Measured (strict, held-apart Moving AI maps, 500 dao / 350 maze-8 / 350 random-25 problems):
# LSTM-64 51 / 17 / 26 % (on the default data: 16 / 10 / 31 %).
base: gamelike-mix.yaml
name: gamelike-mix-lstm64
models:
  - kind: lstm
    name: lstm64
    hidden: 64
