# Issue 18: the learned correction of the free-space field (a value-iteration-network-style cost map on unknown
# cells, jaxnav.agents.field.cost_map), fitted by evolution strategies on the planner's own success on the planner
# presets' training maps (mixture B), on a 64-cell window with 4 sweeps (8x cheaper than planner.yaml's 128 cells
# and 8 sweeps; the cost map reads a 3 x 3 neighbourhood, so its weights do not depend on the window's size).
# python -m jaxnav.train --config field-fit prints the weights; configs/planner-costed.yaml holds them.
algo: field-fit
name: field-fit
data:
  mix: maze:2,random:2,rooms:4,caves:4,open:4
  mix_size: 256
  max_path_length: 300
window:
  size: 64
  sweeps: 4
generations: 12
pairs: 8
sigma: 0.1
learning_rate: 0.05
problems: 512
