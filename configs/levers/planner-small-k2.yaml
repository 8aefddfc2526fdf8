# Issue 24: planner-small.yaml (best-small) with two sweeps a step instead of four, for the agent and its device
# teacher: the lever "fewer sweeps a step" (benchmarks/README.md, "Where the time goes"). On dev the free-space planner
# alone loses 5.4 / 3.2 / 3.2 points at 2x the A* steps with two sweeps (docs/results.md, "Sweeps a step on the 32-cell
# window"); this preset asks whether the learned agent wins them back. The same data, recipe and DAgger rounds.
# Measured on dev, seed 0: 64.2 / 30.0 / 96.0 % at 2x the A* steps against best-small's 69.8 / 34.5 / 98.5 (76.6 /
# 44.2 / 100 at 10x against 76.4 / 41.2 / 100): it does not, so best-small keeps four sweeps (docs/results.md).
base: planner-small  # configs/planner-small.yaml
name: planner-small-k2
models:
  - kind: planner-lstm
    name: planner11
    hidden: 11
    field_prior: 4.0
    field_scale: 4.0
    safe_moves: true
    window:
      size: 32
      sweeps: 2
dagger:
  window:
    size: 32
    sweeps: 2
