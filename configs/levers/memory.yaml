# Issue 10, lever 4: the memory agent (jaxnav.agents.memory). A 64-cell LSTM fed, beside best-dagger.yaml's inputs
# (the 11 scaled inputs, goal-sincos, goal-rel-prev, distance-bounded), a 7x7 egocentric crop of a map memory
# kept in its carry: known-free, known-blocked (what its own ranges proved, rays recorded 5 cells out), visit
# counts (min(n, 4) / 4) and the goal cell: 196 more inputs, 71,432 weights. The memory is state, not weights: a
# goal-centred toroidal 32x32 grid of three u8 channels, 3,072 bytes per agent (3,584 B with the LSTM carry).
# Same data as best-dagger.yaml (mixture B, 8x Table I's steps), 10 epochs instead of 19 (an update costs about 1.5x:
# the crop features are a scan over each sequence), whole paths per sequence (train.align_paths), then 2 DAgger
# rounds with the D* Lite teacher as in best-dagger.yaml.
# Measured (strict, held-apart Moving AI maps, 500 dao / 350 maze-8 / 350 random-25 problems): 87 / 31 / 78 %
# (best-dagger.yaml: 90 / 32 / 71 %; D* Lite on the same problems 96 / 39 / 99 %). Val accuracy 95.4 %. 1,165 s to
# train here (2 cores, load 9-14, other jobs running; about 540 s at load 6).
base: best-dagger  # configs/best-dagger.yaml: its data, training and DAgger rounds, but these
name: memory
train:
  epochs: 10
  align_paths: true  # no path cut by a sequence start (20 % of the steps otherwise)
models:
  - kind: memory-lstm
    name: memory64
    hidden: 64
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
    memory:
      grid: 32
      crop: 7
      radius: 5
      visit_cap: 4
      goal_channel: true
