# SAC+HER hyperparameters (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options or SACHERConfig fields (train/offpolicy.py).
# gamma 0.95, reward_scale 10, init_alpha 0.05 and lr 1e-3 come from short CPU runs (16 envs,
# UTD 4, 64x64: Env2 SR@50 ~0.6 training after ~20k steps); the parallel-env, batch and
# UTD settings are their GPU scale-up.
# reward -d (not the study's -d², which evaluation still scores): near the goal -d² differs by
# less than the critic's fitting error, so SAC/TD3 stalled at ~5 cm; -d keeps a constant slope
# (CPU, 16 envs, 32k steps, Env2 goal obs: TD3 SR@50 0.45 -> 0.86, SAC 0.81 -> 0.89).
default:
  num_envs: 1024
  collect_steps: 1
  grad_steps: 8
  iterations_per_chunk: 100
  buffer_size: 1000000
  batch_size: 1024
  learning_starts: 10000
  hidden: [256, 256]
  gamma: 0.95
  reward_scale: 10.0
  init_alpha: 0.05
  actor_lr: 0.001
  critic_lr: 0.001
  alpha_lr: 0.001
  tau: 0.005
  reward: distance
  her_strategy: future
  her_k: 4

# Env1: her_goal_stats, as TD3+HER's (its fixed goal alone normalises every relabelled goal to the
# clip). CPU profile, seeds 0-9 in one program (2-core CPU, 2026-12-21): SR@5 0.70 -> 1.00,
# final distance 4.41 ± 3.48 mm (max 12.85) -> 1.47 ± 0.71 mm (max 2.71)
# (docs/bench/her_goal_stats/sac_her_env1_*).
WidowxReach-Fixed-v0:
  obs: dict
  total_steps: 2000000
  her_goal_stats: true

# Env2: the sparse 5 mm reward and gamma 0.98, as for TD3+HER (td3_her.yaml says why). H100,
# bench/offpolicy.py: SR@20 >= 0.95 after 4.6 s of training with it, not in 90 s on -d.
# 10M steps at the GPU profile (was 5M; training success was still rising at 5M): the mjx
# cell (H200, 10 seeds in one program, 1,000 episodes a seed): SR@5 mean 0.882 / min 0.802 ->
# 0.920 / 0.906, every seed 0.906-0.934, SR@20 0.970 -> 0.979 (the cell before:
# git show c390f18:docs/results/mjx/sac_her_env2/eval.json).
WidowxReach-Random-v0:
  obs: dict_base
  total_steps: 10000000
  reward: sparse
  sparse_threshold: 0.005
  gamma: 0.98

# On a machine without a GPU (or with --platform cpu) train/platform.py's CPU_PROFILE
# applies on top: the CPU sizes and step budgets (its comments say what they were measured
# against).
