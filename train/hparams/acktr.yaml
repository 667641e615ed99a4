# JAX ACKTR (train/acktr.py, K-FAC in train/kfac.py) per env (RL-Zoo style): `default`, then
# `<env>`, then `<env>/<obs>`. Keys are RunConfig fields, env options or ACKTRConfig fields;
# trains on -d (evaluation scores the study's -d²).
default:
  num_envs: 64
  rollout_len: 20
  hidden: [64, 64]
  learning_rate: 0.25
  max_kl: 0.001
  init_log_std: -1.0
  reward: distance
  total_steps: 2000000

WidowxReach-Fixed-v0:
  obs: paper

WidowxReach-Random-v0:
  obs: goal
  total_steps: 5000000
