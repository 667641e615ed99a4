# Study cell td3_env1: pinned, resolved from this file alone (not train/hparams).
# Episodes: 100 steps of the study's -d^2 reward, never ended early (the study's code).
# Untuned values: SB2 TD3's (lr 3e-4, target noise 0.2, actor every 2nd update) except batch 100 (SB2 128), buffer 200,000 (50,000) and 2 updates every 2 env steps (SB2 100 every 100): the study page lists these.
# The tuned fields (train/search/td3.yaml) replace theirs per cell.
algo: td3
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
