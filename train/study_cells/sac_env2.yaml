# Study cell sac_env2: pinned, resolved from this file alone (not train/hparams).
# Episodes: 100 steps of the study's -d^2 reward, never ended early (the study's code).
# Untuned values: SB2 SAC's (one update per env step, batch 64, lr 3e-4, auto entropy) except buffer 200,000 (SB2 50,000): the study page lists it.
# The tuned fields (train/search/sac.yaml) replace theirs per cell.
algo: sac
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
  batch_size: 64
  learning_starts: 100
  hidden:
  - 64
  - 64
  activation: relu
  normalize_obs: true
  n_critics: 2
  policy_delay: 1
  actor_lr: 0.0003
  critic_lr: 0.0003
  alpha_lr: 0.0003
  gamma: 0.99
  tau: 0.005
  init_alpha: 1.0
  noise_correlation: 0.0
  reward_scale: 1.0
  action_l2: 0.0
