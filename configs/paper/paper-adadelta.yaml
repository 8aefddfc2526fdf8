# The paper's experiment with Table II's solver exactly: Adadelta, learning rate 0.1 (fixed),
# rho ("momentum") 0.95, L1 weight regularization 1e-5, sequences of 512 steps. Adadelta's
# epsilon (Caffe's "delta") is not given in the paper; optax's default 1e-6 is kept.
# Slow: with lr 0.1 the step size settles near lr * sqrt(eps) = 1e-4, so it needs many epochs.
name: paper-adadelta
train:
  seq_len: 512
  batch_size: 1
  epochs: 600
  optimizer: adadelta
  learning_rate: 0.1
  rho: 0.95
  adadelta_eps: 1.0e-6
  schedule: constant
  l1: 1.0e-5
models:
  - kind: lstm
  - kind: mlp
