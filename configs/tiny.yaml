# A seconds-long run for tests and notebooks: tiny datasets, short sequences, a few epochs.
# On a clean machine the generated maps are made once first (about a minute); then cached.
name: tiny
data:
  train_steps: 2048
  val_steps: 512
train:
  seq_len: 128
  batch_size: 4
  epochs: 4
  optimizer: adam
  learning_rate: 0.03
  checkpoint_every: 1
models:
  - kind: lstm
  - kind: mlp
