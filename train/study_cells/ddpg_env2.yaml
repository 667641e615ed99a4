# Study cell ddpg_env2: pinned, resolved from this file alone (not train/hparams).
# Episodes: 100 steps of the study's -d^2 reward, never ended early (the study's code).
# Untuned values: SB2 DDPG's (batch 128, actor lr 1e-4, critic lr 1e-3, tau 0.001) except one update per env step (SB2 50 per 100) and buffer 200,000 (50,000): the study page lists these.
# The tuned fields (train/search/ddpg.yaml) replace theirs per cell.
algo: ddpg
env: WidowxReach-Random-v0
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
  collect_steps: 1
  grad_steps: 1
  iterations_per_chunk: 2000
  buffer_size: 200000
  batch_size: 128
  learning_starts: 100
  hidden:
  - 64
  - 64
  activation: relu
  normalize_obs: true
  n_critics: 1
  policy_delay: 1
  actor_lr: 0.0001
  critic_lr: 0.001
  gamma: 0.99
  tau: 0.001
  exploration_noise: 0.1
  noise_correlation: 0.0
  target_noise: 0.0
  noise_clip: 0.5
  reward_scale: 1.0
  action_l2: 0.0
