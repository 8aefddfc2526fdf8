# What moves the online numbers: the default LSTM beside two ablations of its inputs, same
# data and training. lstm-noprev: the previous-action input is held at 0 (the network cannot
# copy its last move); lstm-raw: the raw, unscaled inputs (ranges uncapped, distance in
# cells, angle in radians, previous move index 0-7), like the authors' unnormalised inputs.
# Evaluate with: python -m jaxnav.evaluate --run RUN --maps ... --protocol both --pieces
name: ablations
data:
  label: wastar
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
  - kind: lstm
    name: lstm-noprev
    prev_encoding: none
  - kind: lstm
    name: lstm-raw
    scale_inputs: false
