# Study cell acktr_env1: pinned, resolved from this file alone (not train/hparams).
# Episodes: 100 steps of the study's -d^2 reward, never ended early (the study's code).
# Untuned values: SB2 ACKTR defaults: 8 envs x 20 steps, lr 0.25 linear, kfac clip 0.001, vf 0.25, ent 0.01.
# The tuned fields (train/search/acktr.yaml) replace theirs per cell.
algo: acktr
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
  num_envs: 8
  rollout_len: 20
  updates_per_chunk: 10
  hidden:
  - 64
  - 64
  activation: tanh
  normalize_obs: true
  normalize_advantages: true
  lr_schedule: linear
  learning_rate: 0.25
  gamma: 0.99
  gae_lambda: 1.0
  init_log_std: 0.0
  reward_scale: 1.0
  max_kl: 0.001
  damping: 0.01
  stats_decay: 0.95
  momentum: 0.9
  vf_coef: 0.25
  ent_coef: 0.01
  inverse_every: 2
  inverse_iters: 30
