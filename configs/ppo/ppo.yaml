# Recurrent PPO (issue 11) after the paper's supervised recipe: `python -m jaxnav.train --config ppo`
# trains configs/paper/paper-lstm.yaml into RUN/supervised first (about 2 minutes), then fine-tunes its LSTM
# (1,256 weights; the critic is separate and not deployed) by acting on the generated training maps
# under the strict protocol. Evaluate the run folder like any other: python -m jaxnav.evaluate --run RUN.
algo: ppo
name: ppo
supervised: configs/paper-lstm.yaml  # an old path: found by its name (configs/paper/paper-lstm.yaml)
init: null  # a supervised run folder to start from instead; 'scratch' = fresh parameters
protocol: strict
seed: 0
chunk_updates: 10
max_seconds: 1200  # stop after 20 minutes of PPO at most (the run folder is still written)
data:
  goals_per_map: 8  # 5 maps x 8 goals x 1 MiB (f32 fields of 512x512) = 40 MiB
  starts_per_goal: 512
  max_length: 300
ppo:
  num_envs: 1024
  num_steps: 64
  num_updates: 4000  # about 10 minutes on 2 quiet cores
  update_epochs: 2
  num_minibatches: 2
  learning_rate: 0.01  # measured: 3e-4 barely moved the policy (KL ~1e-6); 1e-3 / 3e-3 / 1e-2 rising (README)
  ent_coef: 0.0
  num_devices: 0  # every core: one XLA CPU device per core (set when XLA_FLAGS does not say), the envs split
  goal_reward: 1.0
  step_cost: 0.01
  shaping: 0.1
  shaping_gamma: 1.0  # phi(s') - phi(s); with 0.99 the shaping pays for staying far (measured: worse)
  bc_coef: 0.0  # measured: BC to the field's optimal moves (0.2, fading over 150 updates) made it worse
  curriculum_updates: 0
  critic_hidden: 16  # measured: 1.23x the end-to-end speed of 64 and as good after the same wall time (README)
