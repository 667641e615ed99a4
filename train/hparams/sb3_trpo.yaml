# sb3-contrib TRPO (train/sb3.py): 8 envs, VecNormalize; n_steps per env (8 x 256 per update).
default:
  num_envs: 8
  normalize: true
  n_steps: 256
  batch_size: 128
  gamma: 0.99
  gae_lambda: 0.95
  target_kl: 0.01
  learning_rate: 0.001
  total_steps: 200000

WidowxReach-Fixed-v0:
  obs: paper

WidowxReach-Random-v0:
  obs: paper
