run:
  algo: td3
  env: WidowxReach-Random-v0
  obs: goal_base
  env_options:
    reward: distance_bonus
    sparse_threshold: 0.005
  seeds: 1
  seed: 0
  total_steps: 2000000
  run: laptop_td3
  runs_dir: runs
  eval_episodes: 100
  checkpoint_every: 1
  checkpoint_interval_s: 30.0
  platform: cpu
algo:
  num_envs: 16
  collect_steps: 1
  grad_steps: 2
  iterations_per_chunk: 250
  buffer_size: 500000
  batch_size: 256
  learning_starts: 1000
  hidden:
  - 64
  - 64
  activation: relu
  normalize_obs: true
  n_critics: 2
  policy_delay: 2
  actor_lr: 0.001
  critic_lr: 0.001
  gamma: 0.98
  tau: 0.005
  noise_correlation: 0.0
  reward_scale: 10.0
  action_l2: 0.01
  lr_schedule: constant
  total_iterations: 125000
  exploration_noise: 0.3
  target_noise: 0.2
  noise_clip: 0.5
