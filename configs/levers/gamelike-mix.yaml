# Lever 2 of issue 10: train on maps like the test maps. The paper's recipe (paper-lstm.yaml)
# on a generated mixture of the paper's maze/random kinds and three game-like kinds
# (jaxnav.maps.gamelike: rooms and doors, cellular-automaton caves, open areas with
# scattered obstacles), two 256x256 training maps of each kind and one validation map per
# kind, built once into the cache from the seed alone (nothing to download).
# Measured (strict, held-apart Moving AI maps, 500 dao / 350 maze-8 / 350 random-25 problems):
# LSTM 23 / 12 / 23 %, MLP 65 / 24 / 29 % (default data: LSTM 16 / 8 / 25 %, MLP 16 / 12 / 31 %).
name: gamelike-mix
data:
  mix: maze:2,random:2,rooms:2,caves:2,open:2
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
models:
  - kind: lstm
  - kind: mlp
