# Figure 3, "deep input to hidden": a Dense layer before the 12-cell LSTM.
name: lstm-deep-in
models:
  - kind: lstm-deep-in
    deep_dense: [24]
