# JAX TRPO (train/trpo.py) per env (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options or TRPOConfig fields (learning_rate is the value
# network's Adam rate); trains on -d (evaluation scores the study's -d²).
default:
  num_envs: 64
  rollout_len: 64
  hidden: [64, 64]
  max_kl: 0.01
  learning_rate: 0.001
  init_log_std: -1.0
  reward: distance
  total_steps: 2000000

WidowxReach-Fixed-v0:
  obs: paper

WidowxReach-Random-v0:
  obs: goal
  total_steps: 5000000
