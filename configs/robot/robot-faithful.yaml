# The authors' robot code (nikfio/LSTM_on_Create2, branch out-direction), its choices and bugs kept
# as explicit switches, on the same simulated lab as configs/robot/robot.yaml.
task: robot
name: robot-faithful
labels:
  goal_angle: world     # world-frame bearing atan2(dy, dx) instead of the angle relative to the heading
  from_yaw: true        # labels from odometry yaw changes
  wrap_yaw: false       # bug: yaw differences not wrapped (a +-pi crossing becomes a +-90 deg label)
  lag: 1                # bug: labels lag the states by one step
  round_ranges: true    # bug: section averages rounded to whole metres in training data, not online
train:
  seq_len: 30
  optimizer: adadelta   # Table II's solver and rate
  learning_rate: 0.1
  rho: 0.95
  l1: 0.00001
eval:
  turn_sign: -1.0       # bug: the turn sign inverted between training and deployment
  fixed_budget: 400     # the authors had no step limit; 400 steps = 200 s of driving
