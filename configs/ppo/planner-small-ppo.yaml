# Issue 18, the lever "PPO after DAgger" (measured on dev: not better on every family, docs/planner.md).
# configs/planner-small.yaml (the planner agent at paper size, 1,461 weights) trained into RUN/supervised, then
# recurrent PPO on its own mixture-B training maps under the strict protocol. The rollout stores the window's field features
# beside each observation, so the update replays the network alone (the fused LSTM path, then the prior); the critic
# (separate, not deployed) reads the field features too. Reward:
# ppo.yaml's (goal 1, step cost 0.01, the true distance field as the shaping potential), with an entropy term.
base: ppo  # configs/ppo/ppo.yaml: the same PPO settings but these
name: planner-small-ppo
supervised: configs/planner-small.yaml
max_seconds: 1200
data:
  goals_per_map: 8  # 16 maps x 8 goals x 256 KiB (f32 fields of 256x256) = 32 MiB
ppo:
  num_envs: 512
  num_steps: 64
  num_updates: 200
  learning_rate: 0.001
  ent_coef: 0.003
