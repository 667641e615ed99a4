# SB3 PPO (train/sb3.py): the study's SB2-era PPO2 settings, 8 envs, VecNormalize.
default:
  num_envs: 8
  normalize: true
  n_steps: 128
  n_epochs: 4
  batch_size: 256
  learning_rate: 0.00025
  clip_range: 0.2
  vf_coef: 0.5
  ent_coef: 0.01
  total_steps: 200000

WidowxReach-Fixed-v0:
  obs: paper

WidowxReach-Random-v0:
  obs: paper
