# Issues 10 and 11, target (b): the best learned agent of any size measured here. configs/best-dagger.yaml
# (a 64-cell LSTM, 21,256 weights with the extra inputs, mixture B with 8x Table I's steps, the masked loss,
# then 2 DAgger rounds with the D* Lite teacher) trained into RUN/supervised, then recurrent PPO on its own
# mixture-B training maps (the critic is separate and not deployed: the agent keeps its 21,256 weights).
# Measured (README "Recurrent PPO"): see the table there. Evaluate the run folder like any other:
#   python -m jaxnav.evaluate --run RUN
algo: ppo
name: best
supervised: configs/best-dagger.yaml
init: null
protocol: strict
seed: 0
chunk_updates: 10
max_seconds: 1200  # stop after 20 minutes of PPO at most (the run folder is still written)
data:
  goals_per_map: 8  # 16 maps x 8 goals x 256 KiB (f32 fields of 256x256) = 32 MiB
  starts_per_goal: 512
  max_length: 300
ppo:
  num_envs: 1024
  num_steps: 64
  num_updates: 1000  # chosen on training success (80 % over the last 20 updates, against 73 % after 400)
  update_epochs: 2
  num_minibatches: 2
  learning_rate: 0.003  # a third of ppo.yaml's: this start is already good
  ent_coef: 0.0
  num_devices: 0  # every core
  goal_reward: 1.0
  step_cost: 0.01
  shaping: 0.1
  shaping_gamma: 1.0
  bc_coef: 0.0
  curriculum_updates: 0
  critic_hidden: 16
