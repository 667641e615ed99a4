run:
  algo: ppo
  env: WidowxReach-Random-v0
  obs: goal_base
  env_options:
    reward: distance_bonus
    sparse_threshold: 0.005
  seeds: 10
  seed: 0
  total_steps: 5000000
  run: ppo_ent02
  runs_dir: runs
  eval_episodes: 1000
  checkpoint_every: 1
  checkpoint_interval_s: 30.0
  platform: cpu
algo:
  num_envs: 128
  rollout_len: 32
  updates_per_chunk: 10
  hidden:
  - 64
  - 64
  activation: tanh
  normalize_obs: true
  normalize_advantages: true
  lr_schedule: linear
  total_updates: 1221
  learning_rate: 0.001
  gamma: 0.98
  gae_lambda: 0.95
  init_log_std: -1.0
  reward_scale: 1.0
  minibatches: 4
  epochs: 4
  clip_value: false
  clip_eps: 0.2
  vf_coef: 0.5
  ent_coef: 0.02
  max_grad_norm: 0.5
