# The paper's experiment, and `python -m jaxnav.train`'s default: the LSTM of Figure 6
# (1,256 parameters; trained first, the headline) and the MLP of Figure 7 (13,768), on the
# Table I datasets built from the embedded generated maze/random maps, with Table II's
# sequences of 512 steps and L1 regularization 1e-5. Labels come from a weighted A*
# (heuristic x25), the teacher of the authors' public code; optimal labels (field, astar)
# reach the same accuracy but far lower online success (see the README).
#
# Solver: Table II's Adadelta (lr 0.1, rho 0.95) is the preset paper-adadelta.yaml; measured
# on this data it climbs too slowly to reach the paper's accuracy in a practical time, so the
# default uses Adam with a cosine decay, which reaches it in well under a minute.
name: paper-lstm
data:
  label: wastar  # the authors' teacher: weighted A* (heuristic x25); field / astar are optimal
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
