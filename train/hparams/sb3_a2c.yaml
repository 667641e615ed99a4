# SB3 A2C (train/sb3.py): 8 envs and VecNormalize as in the study; keys are SB3's A2C keywords
# or train.sb3.SB3Config fields. Values: the study's SB2-era RL-Zoo settings for this env.
default:
  num_envs: 8
  normalize: true
  learning_rate: 0.0007
  n_steps: 5
  gamma: 0.99
  gae_lambda: 1.0
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  rms_prop_eps: 0.00005
  total_steps: 200000

WidowxReach-Fixed-v0:
  obs: paper

WidowxReach-Random-v0:
  obs: paper
