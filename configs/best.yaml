# The best learned agent of any size measured here = planner.yaml (issue 18, 6,921 weights, 24.3 kB of state): the
# planner agent, a 32-cell LSTM fed the free-space field's relative neighbour distances from a 64-cell knowledge window
# in its carry, DAgger with the device teacher. On the held-apart test maps it beats the previous best (PPO after
# DAgger on a 64-cell LSTM, 21,256 weights, now configs/ppo/best-ppo.yaml) on every family: README "What each stage
# adds". A supervised run (no PPO stage): python -m jaxnav.train --config best --out RUN
base: planner  # configs/planner.yaml, renamed: the same data, model, training and DAgger rounds
name: best
