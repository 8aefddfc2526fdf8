# Issues 10 and 11, target (b): the best learned agent of any size before issue 18 (configs/best.yaml until then).
# configs/best-dagger.yaml (a 64-cell LSTM, 21,256 weights with the extra inputs, mixture B with 8x Table I's steps, the masked loss,
# then 2 DAgger rounds with the D* Lite teacher) trained into RUN/supervised, then recurrent PPO on its own
# mixture-B training maps (the critic is separate and not deployed: the agent keeps its 21,256 weights).
# Measured (README "Recurrent PPO"): see the table there. Evaluate the run folder like any other:
#   python -m jaxnav.evaluate --run RUN
base: ppo  # configs/ppo/ppo.yaml: the same PPO settings but these
name: best-ppo
supervised: configs/best-dagger.yaml
data:
  goals_per_map: 8  # 16 maps x 8 goals x 256 KiB (f32 fields of 256x256) = 32 MiB
ppo:
  num_updates: 1000  # chosen on training success (80 % over the last 20 updates, against 73 % after 400)
  learning_rate: 0.003  # a third of ppo.yaml's: this start is already good
