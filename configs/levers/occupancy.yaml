# Occupancy anticipation: a small convolutional network (4 dilated 3 x 3 convolutions, 8 channels, a receptive
# field of 31 cells) that predicts, for every unknown cell of a 32-cell knowledge window, the probability that it is
# blocked, from what the window holds around it; trained by supervised learning on the windows that the free-space
# planner's walks (best-small's window: 32 cells, 4 sweeps) leave on the planner presets' training maps (mixture B),
# beside the 5-weight baseline (a logistic regression on the cost map's 3 x 3 features) and the fill rate.
# python -m jaxnav.train --config occupancy; then python -m jaxnav.evaluate --run RUN --maps ... --split test
# reports the calibration on held-apart Moving AI maps (jaxnav.evaluation.occupancy).
algo: occupancy
name: occupancy
data:
  mix: maze:2,random:2,rooms:4,caves:4,open:4
  mix_size: 256
  max_path_length: 300
window:
  size: 32
  sweeps: 4
