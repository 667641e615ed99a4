# JAX ACKTR (train/acktr.py, K-FAC in train/kfac.py) per env (RL-Zoo style): `default`, then
# `<env>`, then `<env>/<obs>`. Keys are RunConfig fields, env options or ACKTRConfig fields.
# Trains on -d (on the study's -d² it diverged on 2 of 3 seeds). With the measured-KL check,
# 16 envs, 400k steps: SR@5 1.00 on 8 of 8 seeds for every max_kl in 1e-3..3e-2 (CPU;
# docs/benchmarks.md).
default:
  num_envs: 16
  rollout_len: 20
  hidden: [64, 64]
  learning_rate: 0.25
  max_kl: 0.003
  init_log_std: -0.5
  reward: distance
  total_steps: 400000

# Env1: gamma 0.95 and init_log_std -1.0 (A2C's Env1 values) put every seed within 5 mm: at
# gamma 0.99 and -0.5, 2 of 20 seeds stopped at 5.3 / 5.7 mm (CPU, 400k, seeds 0-19, 10 per
# program: final distance 2.83 mm mean, 5.70 max -> 1.40 ± 0.79 mm, 2.97 max, SR@5 0.90 ->
# 1.00; gamma 0.95 alone: 20/20, 2.23 mm mean; raw: docs/bench/acktr_env1/).
WidowxReach-Fixed-v0:
  obs: paper
  gamma: 0.95
  init_log_std: -1.0

# Env2 (goal obs), 5M steps, an entropy bonus that keeps the log-std from collapsing before the
# arm learns goals behind and low (CPU, seeds 0 and 1, 1000 episodes each: SR@50 0.95 / 0.94 ->
# 0.98 / 1.00, SR@5 0.48 / 0.52 -> 0.78 / 0.75; docs/benchmarks.md).
# 100 updates a chunk (32,000 steps between checkpoints, not 3,200: 938 s -> 310 s
# of training, the same success). PPO's 1 per step within 5 mm (distance_bonus) on top of -d
# closes the last 20 -> 5 mm (seeds 0-3, 1000 episodes: SR@5 0.78 / 0.75 on 0, 1 -> 0.93 / 0.92 /
# 0.91 / 0.95).
# Then gamma 0.98 (was 0.99), as PPO's and TD3's with the bonus: the mjx cell, seeds 0-9 in one
# program, CPU profile, 1,000 episodes a seed: SR@5 mean 0.906 / min 0.776 -> 0.934 / 0.887
# (docs/results/mjx/acktr_env2/; the cell before it:
# git show 1851c0e:docs/results/mjx/acktr_env2/eval.json).
WidowxReach-Random-v0:
  obs: goal
  gamma: 0.98
  ent_coef: 0.005
  reward: distance_bonus
  sparse_threshold: 0.005
  updates_per_chunk: 100
  total_steps: 5000000
