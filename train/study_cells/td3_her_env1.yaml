# Study cell td3_her_env1: pinned, resolved from this file alone (not train/hparams).
# Episodes: 100 steps of the study's -d^2 reward, never ended early (the study's code).
# Untuned values: SB2 HER around TD3: future strategy, 4 sampled goals; the td3 cells' values (the study page lists where they differ from SB2's).
# The tuned fields (train/search/td3_her.yaml) replace theirs per cell.
algo: td3_her
env: WidowxReach-Fixed-v0
obs: dict
env_options:
  reward: dense
  episode_length: 100
  dynamics: kinematic
  termination: false
  action_scale: 1.0
  ctrl_dt: 0.1
algo_config:
  num_envs: 1
  collect_steps: 2
  grad_steps: 2
  iterations_per_chunk: 1000
  buffer_size: 200000
  batch_size: 100
  learning_starts: 100
  hidden:
  - 64
  - 64
  activation: relu
  normalize_obs: true
  n_critics: 2
  policy_delay: 2
  her_strategy: future
  her_k: 4.0
  actor_lr: 0.0003
  critic_lr: 0.0003
  gamma: 0.99
  tau: 0.005
  exploration_noise: 0.1
  noise_correlation: 0.0
  target_noise: 0.2
  noise_clip: 0.5
  reward_scale: 1.0
  action_l2: 0.0
