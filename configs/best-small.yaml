# Issue 10, target (a): the best agent of at most 1,640 weights measured here = memory-small.yaml (1,472 weights):
# levers 1 (five extra inputs, masked loss), 2 (mixture B training maps), 3 (DAgger, D* Lite teacher on the
# agent's own knowledge) and 4 (the map memory: a 3x3 crop of known-free / known-blocked / visits / goal cells of
# a goal-centred 32x32 memory in the carry, 3,072 bytes of state per agent, read by a 6-cell LSTM).
# Before the memory agent this preset was dagger.yaml (1,496 weights, 86 / 20 / 34 %); see the README table.
base: memory-small  # configs/levers/memory-small.yaml, renamed: the same data, model, training and DAgger rounds
name: best-small
