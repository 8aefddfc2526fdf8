# Figure 3, "stacking LSTM layers": two LSTM layers of 12 cells.
name: lstm-stack
models:
  - kind: lstm-stack
    stack_layers: 2
