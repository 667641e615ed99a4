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
  updates_per_chunk: 100  # 8,000 env steps a chunk: one checkpoint per chunk, not per 800 steps

WidowxReach-Fixed-v0:
  obs: paper

# Env2 (goal obs): 128 envs x 8 steps, Adam 1e-3, GAE 0.95 and normalised advantages
# (CPU, 30M steps, ~4 min on 2 cores: SR@50 0.91, SR@5 0.72; the Env1 settings at 5M: SR@50 0.15;
# with only GAE and normalised advantages added, 10M: 0.73; docs/benchmarks.md).
WidowxReach-Random-v0:
  obs: goal_base
  reward: distance_bonus
  sparse_threshold: 0.005
  gamma: 0.98
  ent_coef: 0.01
  bound_coef: 1.0
  num_envs: 128
  rollout_len: 8
  optimizer: adam
  learning_rate: 0.001
  gae_lambda: 0.95
  normalize_advantages: true
  total_steps: 30000000
