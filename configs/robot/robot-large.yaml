# The data set the paper could not afford: hundreds of thousands of samples from the simulated lab.
task: robot
name: robot-large
data:
  train_samples: 300000
  val_samples: 20000
  cache_dir: runs/cache-robot   # git-ignored
model:
  hidden: 64            # 12 cells underfit this much data (87.5 % against 91.8 % at 100,000 samples)
train:
  batch_size: 64
  epochs: 30
  learning_rate: 0.005
  schedule: cosine      # with the mirror: 93.96 % validation, 95.7 % success within 3 m (93.5 / 95.0 % without)
  augment: mirror
eval:
  bins: [0.5, 1, 2, 3, 4, 5, 6, 7, 8, 10]
  problems_per_bin: 100
