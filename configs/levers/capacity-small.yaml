# Levers 1 and 4 at paper size: the 12-cell LSTM with the previous move one-hot instead (1,640 weights) and a
# 14-cell GRU with the five extra inputs, both on inputs-masked.yaml's data and masked loss.
base: inputs-masked.yaml
name: capacity-small
models:
  - kind: lstm
    name: lstm-onehot
    extra_inputs: [prev-onehot]
  - kind: gru
    name: gru14
    hidden: 14
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
