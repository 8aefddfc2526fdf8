# The best learned agent of any size measured here = planner-costed.yaml (issue 18, 6,921 weights, 70.3 kB of state):
# the planner agent, a 32-cell LSTM fed the relative neighbour distances of the field over a 128-cell knowledge window
# in its carry (8 sweeps a step), the field priced by the learned cost map on unknown cells (fitted by
# configs/levers/field-fit.yaml), DAgger with the device teacher on the same window. Chosen on the dev half of the
# shared maps, where it was above planner.yaml (the free-space field) on every family: docs/planner.md. Before it:
# planner.yaml, and before issue 18 PPO after DAgger on a 64-cell LSTM (configs/ppo/best-ppo.yaml).
# python -m jaxnav.train --config best --out RUN
base: planner-costed  # configs/planner-costed.yaml, renamed: the same data, model, cost map, training and DAgger
name: best
