run:
  algo: ddpg
  env: WidowxReach-Random-v0
  obs: goal_base
  env_options:
    reward: distance_bonus
    sparse_threshold: 0.005
  seeds: 1
  seed: 0
  total_steps: 2000000
  run: laptop_ddpg
  runs_dir: runs
  eval_episodes: 100
  checkpoint_every: 1
  checkpoint_interval_s: 30.0
  platform: cpu
algo:
  num_envs: 32
  collect_steps: 1
  grad_steps: 1
  iterations_per_chunk: 250
  buffer_size: 500000
  batch_size: 256
  learning_starts: 1000
  hidden:
  - 128
  - 128
  activation: relu
  normalize_obs: true
  n_critics: 1
  policy_delay: 1
  actor_lr: 0.001
  critic_lr: 0.001
  gamma: 0.98
  tau: 0.005
  noise_correlation: 0.0
  reward_scale: 10.0
  action_l2: 0.01
  lr_schedule: constant
  total_iterations: 62500
  exploration_noise: 0.3
  target_noise: 0.0
  noise_clip: 0.5
