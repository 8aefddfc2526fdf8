# A seconds-long PPO run for tests and notebooks: the tiny supervised start, a few small updates.
algo: ppo
name: ppo-tiny
supervised: configs/tiny.yaml
protocol: strict
chunk_updates: 2
data:
  goals_per_map: 2
  starts_per_goal: 64
  max_length: 40
ppo:
  num_envs: 64
  num_steps: 16
  num_updates: 6
  update_epochs: 2
  num_minibatches: 2
  learning_rate: 0.003
  shaping: 1.0
