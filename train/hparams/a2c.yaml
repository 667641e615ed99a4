# JAX A2C (train/a2c.py) per env (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options or A2CConfig fields. RMSprop, n-step returns
# (gae_lambda 1) as in Stable-Baselines; trains on -d (evaluation scores the study's -d²).
default:
  num_envs: 64
  rollout_len: 5
  hidden: [64, 64]
  learning_rate: 0.0007
  init_log_std: -1.0
  reward: distance
  total_steps: 2000000

WidowxReach-Fixed-v0:
  obs: paper

WidowxReach-Random-v0:
  obs: goal
  total_steps: 5000000
