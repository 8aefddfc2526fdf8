# Lever 3 of issue 10: DAgger on top of inputs-masked.yaml (levers 1 and 2): the paper's 12-cell LSTM with five
# extra inputs and the masked loss (1,496 weights) on mixture B (gamelike-heavy.yaml's maps), then 4 DAgger rounds
# (jaxnav.training.dagger): 1000 training-map problems a round, labelled by D* Lite run on the agent's own
# knowledge map along the agent's own walk (jaxnav.planning.teacher), beta 0.5 halving each round (a coin per
# problem: the teacher or the agent walks it), 10 epochs a round.
# Measured (strict, held-apart Moving AI maps, 500 dao / 350 maze-8 / 350 random-25 problems): 86 / 20 / 34 %
# (inputs-masked alone: 79 / 27 / 25 %). Val accuracy 77.9 % (the val labels are the full-map teacher's).
# Agent success on the round's training problems: 49.7, 40.3, 46.8, 50.6 %. 756 s here (load about 10).
base: inputs-masked.yaml
name: dagger
dagger:
  rounds: 4
  problems: 1000
  beta: 0.5
  beta_decay: 0.5
  teacher: dstar-lite
  epochs: 10
  learning_rate: 0.01
