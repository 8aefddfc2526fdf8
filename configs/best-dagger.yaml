# Issue 10, target (b): the best supervised + DAgger agent of any size (README "What each lever adds"), and the
# first stage of configs/best.yaml, which fine-tunes it with PPO (issue 11).
# A 64-cell LSTM (21,256 weights with the extra inputs) on mixture B with 8x Table I's steps
# (gamelike-heavy-lstm64.yaml), the five extra inputs and the masked loss (lever 1), then 2 DAgger rounds of
# 1000 problems with the D* Lite teacher on the agent's own knowledge (lever 3), 3 epochs a round.
# Measured (strict, held-apart Moving AI maps, 500 dao / 350 maze-8 / 350 random-25 problems): 90 / 32 / 71 %
# (before DAgger 89 / 32 / 57 %; D* Lite on the same problems 96 / 39 / 99 %): target (b) is missed on every
# family. Val accuracy 95.8 %. 938 s to train here (2 cores, load about 10; 702 s of it supervised).
base: gamelike-heavy-lstm64  # configs/levers/: mixture B, 8x Table I's steps, 19 epochs; then these changes
name: best-dagger
train:
  loss: masked
models:
  - kind: lstm
    name: lstm64
    hidden: 64
    extra_inputs: [goal-sincos, goal-rel-prev, distance-bounded]
dagger:
  rounds: 2
  problems: 1000
  beta: 0.5
  beta_decay: 0.5
  teacher: dstar-lite
  epochs: 3
  learning_rate: 0.005
