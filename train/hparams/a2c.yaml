# JAX A2C (train/a2c.py) per env (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options or A2CConfig fields. RMSprop and n-step returns
# (gae_lambda 1) as in Stable-Baselines. Trains on -d (evaluation scores the study's -d²);
# 16 envs: at a fixed step budget more, smaller updates learn faster; gamma 0.95 with lr 1.5e-3
# (CPU, 6 seeds: SR@5 1.00 at 200k steps; with gamma 0.99 half the seeds failed;
# docs/benchmarks.md, "PPO precision and the on-policy family").
default:
  num_envs: 16
  rollout_len: 5
  hidden: [64, 64]
  learning_rate: 0.0015
  gamma: 0.95
  init_log_std: -1.0
  reward: distance
  total_steps: 400000

WidowxReach-Fixed-v0:
  obs: paper

WidowxReach-Random-v0:  # not measured yet: the PPO budget
  obs: goal
  total_steps: 5000000
