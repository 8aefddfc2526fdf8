# Issue 18: configs/planner.yaml with the learned correction of its field: the cost map on unknown cells
# (jaxnav.agents.field.cost_map) that `python -m jaxnav.train --config field-fit` (configs/levers/field-fit.yaml,
# seed 0, 12 generations, 15 min 26 s here) fitted by evolution strategies on the training maps, in the agent's
# window and in its device teacher's. Same data, model (6,921 weights), state and DAgger rounds as planner.yaml.
base: planner  # configs/planner.yaml
name: planner-costed
models:
  - kind: planner-lstm
    name: planner32
    hidden: 32
    field_prior: 4.0
    field_scale: 4.0
    safe_moves: true  # it never takes a move its own ranges show illegal (issue 26)
    window:
      size: 128
      sweeps: 8
      # bias, blocked-sides, blocked-corners, free-sides, free-corners (runs/field-fit/unknown_cost.yaml)
      unknown_cost: [0.3714, 0.3115, 0.0234, 0.2855, 0.3550]
dagger:
  window:
    size: 128
    sweeps: 8
    unknown_cost: [0.3714, 0.3115, 0.0234, 0.2855, 0.3550]
