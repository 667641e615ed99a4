# SB3 sac (train/sb3.py): one env as in the study, VecNormalize, SB3's defaults otherwise.
default:
  num_envs: 1
  normalize: true
  learning_starts: 1000
  buffer_size: 200000
  total_steps: 200000

WidowxReach-Fixed-v0:
  obs: paper

WidowxReach-Random-v0:
  obs: paper
