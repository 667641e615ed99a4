run:
  algo: sac_her
  env: WidowxReach-Random-v0
  obs: dict
  env_options:
    reward: sparse
    sparse_threshold: 0.005
  seeds: 1
  seed: 0
  total_steps: 1000000
  run: lap_sac_her
  runs_dir: /work/runs
  eval_episodes: 100
  checkpoint_every: 1
  checkpoint_interval_s: 30.0
  platform: cpu
algo:
  num_envs: 16
  collect_steps: 1
  grad_steps: 1
  iterations_per_chunk: 250
  buffer_size: 50000
  batch_size: 256
  learning_starts: 1000
  hidden:
  - 128
  - 128
  activation: relu
  normalize_obs: true
  n_critics: 2
  policy_delay: 1
  actor_lr: 0.001
  critic_lr: 0.001
  gamma: 0.98
  tau: 0.005
  noise_correlation: 0.0
  reward_scale: 10.0
  action_l2: 0.0
  lr_schedule: constant
  total_iterations: 62500
  alpha_lr: 0.001
  init_alpha: 0.05
  her_strategy: future
  her_k: 4.0
  her_goal_stats: false
