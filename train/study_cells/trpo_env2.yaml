# Study cell trpo_env2: pinned, resolved from this file alone (not train/hparams).
# Episodes: 100 steps of the study's -d^2 reward, never ended early (the study's code).
# Untuned values: SB2 TRPO defaults: 1 env x 1024 steps, max_kl 0.01, cg 10 iters damping 0.01, lam 0.98, vf 3 epochs lr 3e-4.
# The tuned fields (train/search/trpo.yaml) replace theirs per cell.
algo: trpo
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
  rollout_len: 1024
  updates_per_chunk: 2
  hidden:
  - 64
  - 64
  activation: tanh
  normalize_obs: true
  normalize_advantages: true
  lr_schedule: constant
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.98
  init_log_std: 0.0
  reward_scale: 1.0
  max_kl: 0.01
  cg_iters: 10
  cg_damping: 0.01
  line_search_steps: 10
  line_search_shrink: 0.5
  vf_epochs: 3
  vf_minibatches: 16
