# The MLP baseline of Figure 7 alone: 11-110-80-40-8, 13,768 parameters, no memory.
name: mlp
models:
  - kind: mlp
    mlp_hidden: [110, 80, 40]
