# Study cell ppo_env1: pinned, resolved from this file alone (not train/hparams).
# Episodes: 100 steps of the study's -d^2 reward, never ended early (the study's code).
# Untuned values: SB2 PPO2 defaults: 8 envs x 128 steps, 4 minibatches x 4 epochs, lr 2.5e-4 constant, clip 0.2 (value clipped too), ent 0.01.
# The tuned fields (train/search/ppo.yaml) replace theirs per cell.
algo: ppo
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
  rollout_len: 128
  updates_per_chunk: 2
  hidden:
  - 64
  - 64
  activation: tanh
  normalize_obs: true
  normalize_advantages: true
  lr_schedule: constant
  learning_rate: 0.00025
  gamma: 0.99
  gae_lambda: 0.95
  init_log_std: 0.0
  reward_scale: 1.0
  minibatches: 4
  epochs: 4
  clip_value: true
  clip_eps: 0.2
  vf_coef: 0.5
  ent_coef: 0.01
  max_grad_norm: 0.5
