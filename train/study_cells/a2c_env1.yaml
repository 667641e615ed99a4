# Study cell a2c_env1: pinned, resolved from this file alone (not train/hparams).
# Episodes: 100 steps of the study's -d^2 reward, never ended early (the study's code).
# Untuned values: SB2 A2C defaults: 8 envs x 5 steps, RMSprop, constant lr 7e-4, ent 0.01, no GAE.
# The tuned fields (train/search/a2c.yaml) replace theirs per cell.
algo: a2c
env: WidowxReach-Fixed-v0
obs: paper
env_options:
  reward: dense
  episode_length: 100
  dynamics: kinematic
  termination: false
  action_scale: 1.0
  ctrl_dt: 0.1
algo_config:
  num_envs: 8
  rollout_len: 5
  updates_per_chunk: 50
  hidden:
  - 64
  - 64
  activation: tanh
  normalize_obs: true
  normalize_advantages: false
  lr_schedule: constant
  learning_rate: 0.0007
  gamma: 0.99
  gae_lambda: 1.0
  init_log_std: 0.0
  reward_scale: 1.0
  optimizer: rmsprop
  vf_coef: 0.5
  ent_coef: 0.01
  max_grad_norm: 0.5
