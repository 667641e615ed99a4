run:
  algo: td3_her
  env: WidowxReach-Random-v0
  obs: dict_base
  env_options:
    reward: sparse
    sparse_threshold: 0.005
  seeds: 10
  seed: 0
  total_steps: 10000000
  run: td3_her_gpu_db
  runs_dir: runs/session
  eval_episodes: 1000
  checkpoint_every: 1
  checkpoint_interval_s: 30.0
  platform: gpu
algo:
  num_envs: 1024
  collect_steps: 1
  grad_steps: 8
  iterations_per_chunk: 100
  buffer_size: 1000000
  batch_size: 1024
  learning_starts: 10000
  hidden:
  - 256
  - 256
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
  total_iterations: 9766
  exploration_noise: 0.3
  target_noise: 0.2
  noise_clip: 0.5
  her_strategy: future
  her_k: 4.0
  her_goal_stats: false
