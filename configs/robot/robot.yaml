# The laser-scanner robot of the paper's Section V, simulated (jaxnav.robot): a 720-beam scanner over
# [-90, +90) deg, 8 section averages + goal distance/angle + heading + previous action -> 5 actions.
# Table VII's sizes: 3,000 training and 1,000 validation samples; sequences of 30 steps.
# The authors' bugs are fixed here; configs/robot/robot-faithful.yaml keeps them as switches.
task: robot
name: robot
seed: 0
map:
  kind: office          # office | movingai (then path: FILE.map and resolution: metres a cell)
  seed: 0
  width_m: 10.0
  height_m: 7.0
  resolution: 0.05
  rooms_per_side: 0     # 0: one open lab with furniture, like the paper's; >= 1: rooms along a corridor
  furniture_per_room: 6
scanner:
  max_range: 30.0
  noise_std: 0.0
  dropout: 0.0
teacher:
  radius: 0.2
  margin: 0.1
  lookahead: 0.75
  straight_band: 0.75  # rad: keep straight while the aim is within 43 deg (fewer, more predictable turns)
  min_distance: 0.5
  max_distance: 8.0
  goal_radius: 0.5
  max_steps: 200
  stall_steps: 8
labels:
  goal_angle: relative  # the authors fed the world-frame bearing atan2(dy, dx)
  from_yaw: false       # labels = the commanded actions
  wrap_yaw: true
  lag: 0
  round_ranges: false
data:
  train_samples: 3000
  val_samples: 1000
  train_seed: 1
  val_seed: 2
model:
  hidden: 12            # Figure 6: LSTMCell(12), Dense(5)
train:
  seq_len: 30
  batch_size: 8         # 2 x 100 sequences of 30 / 8 = 25 updates an epoch (was 16 without the mirror: 6)
  epochs: 150
  optimizer: adam
  learning_rate: 0.01
  schedule: cosine      # the rate decays to 0 over the epochs: the last epochs settle instead of jumping
  augment: mirror       # every training trace also reflected left-right (a mirrored lab): twice the data
  windows: 3            # the training stream also cut 10 and 20 steps later: 3 x the sequences (overlapping)
  heading_jitter: true  # each training sequence's absolute heading turned by one random angle (the label ignores it)
  keep: best            # the parameters of the best validation epoch (early stopping); or final
eval:
  seed: 3
  bins: [0.5, 1, 2, 3, 4, 5, 6, 8]
  problems_per_bin: 40
  success_radius: 0.5
  budget_factor: 3.0
  min_budget: 20
  turn_sign: 1.0
