# PPO hyperparameters per env (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options (reward, dynamics, ...) or PPOConfig fields.
default:
  num_envs: 128
  rollout_len: 32
  minibatches: 4
  epochs: 4
  hidden: [64, 64]
  learning_rate: 0.0003
  init_log_std: -1.0
  total_steps: 2000000

WidowxReach-Fixed-v0:
  obs: paper

WidowxReach-Random-v0:
  obs: goal
  total_steps: 5000000
