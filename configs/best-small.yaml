# Issue 18, target (a): the best agent of at most 1,640 weights measured here = planner-small.yaml (1,461 weights):
# the planner agent, an 11-cell LSTM fed the free-space field's relative neighbour distances from a 32-cell knowledge
# window in its carry (4,488 bytes of state), a learned prior gain, mixture B, then 3 DAgger rounds with the device
# teacher. On the held-apart test maps it beats the previous best-small (the memory agent, configs/levers/
# memory-small.yaml, 1,472 weights) on every family: see the README "What each stage adds".
base: planner-small  # configs/planner-small.yaml, renamed: the same data, model, training and DAgger rounds
name: best-small
