run:
  algo: a2c
  env: WidowxReach-Random-v0
  obs: goal_base
  env_options:
    reward: distance_bonus
    sparse_threshold: 0.005
  seeds: 50
  seed: 0
  total_steps: 30000000
  run: a2c_gpu50_h128
  runs_dir: runs/session
  eval_episodes: 1000
  checkpoint_every: 1
  checkpoint_interval_s: 30.0
  platform: gpu
algo:
  num_envs: 128
  rollout_len: 8
  updates_per_chunk: 100
  hidden:
  - 128
  - 128
  activation: tanh
  normalize_obs: true
  normalize_advantages: true
  lr_schedule: linear
  total_updates: 29297
  learning_rate: 0.001
  gamma: 0.98
  gae_lambda: 0.95
  init_log_std: -1.0
  reward_scale: 1.0
  bound_coef: 1.0
  optimizer: adam
  vf_coef: 0.5
  ent_coef: 0.01
  max_grad_norm: 0.5
  max_kl: 0.0
