# Issue 10, lever 4 at paper size: the memory agent with at most 1,640 weights. A 6-cell LSTM fed, beside the
# 16 inputs of best-small.yaml, a 3x3 crop of the map memory (known-free, known-blocked, visits, the goal cell:
# 36 inputs): 1,472 weights. The memory is state, not weights: a 32x32 grid of three u8 channels, 3,072 bytes
# per agent. Mixture B at 1x Table I's steps (best-small.yaml's data), whole paths per sequence, then 2 DAgger
# rounds (D* Lite teacher).
# Measured (strict, held-apart Moving AI maps, 500 dao / 350 maze-8 / 350 random-25 problems): 86 / 22 / 65 %
# (best-small.yaml, 1,496 weights, 4 DAgger rounds: 86 / 20 / 34 %; greedy 61 / 11 / 5 %; the paper's
# 68 / 26 / 82 %). Val accuracy 81.8 %. 301 s to train here (2 cores, load about 5).
# Without goal_channel and align_paths (hidden 7, 1,492 weights): 84 / 21 / 45 %, 520 s at load about 10.
base: inputs-masked.yaml
name: memory-small
train:
  align_paths: true  # no path cut by a sequence start
models:
  - kind: memory-lstm
    name: memory6  # (measured as memory7: the name does not enter the seeds)
    hidden: 6
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
    memory:
      grid: 32
      crop: 3
      radius: 5
      visit_cap: 4
      goal_channel: true
dagger:
  rounds: 2
  problems: 1000
  beta: 0.5
  beta_decay: 0.5
  teacher: dstar-lite
  epochs: 10
  learning_rate: 0.01
