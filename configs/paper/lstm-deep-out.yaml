# Figure 3, "deep hidden to output": a Dense layer between the 12-cell LSTM and the output.
name: lstm-deep-out
models:
  - kind: lstm-deep-out
    deep_dense: [24]
