run:
  algo: trpo
  env: WidowxReach-Random-v0
  obs: goal_base
  env_options:
    reward: distance_bonus
    sparse_threshold: 0.005
  seeds: 10
  seed: 0
  total_steps: 5000000
  run: trpo_env2_b98
  runs_dir: runs/session
  eval_episodes: 1000
  checkpoint_every: 1
  checkpoint_interval_s: 30.0
  platform: gpu
algo:
  num_envs: 16
  rollout_len: 64
  updates_per_chunk: 10
  hidden:
  - 64
  - 64
  activation: tanh
  normalize_obs: true
  normalize_advantages: true
  lr_schedule: linear
  total_updates: 4883
  learning_rate: 0.001
  gamma: 0.98
  gae_lambda: 0.95
  init_log_std: -1.0
  reward_scale: 1.0
  max_kl: 0.01
  cg_iters: 15
  cg_damping: 0.1
  line_search_steps: 10
  line_search_shrink: 0.8
  vf_epochs: 10
  vf_minibatches: 4
