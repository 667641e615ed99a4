# SAC hyperparameters (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options or SACConfig fields (train/offpolicy.py).
# gamma 0.95, reward_scale 10, init_alpha 0.05 and lr 1e-3 come from short CPU runs (16 envs,
# UTD 4, 64x64: Env1 SR@50 1.0 and SR@20 ~1.0 after ~15k steps); the parallel-env, batch and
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

WidowxReach-Fixed-v0:
  obs: goal
  total_steps: 2000000

# Env2: the goal in the base's frame (goal_base, was goal), as TD3's, PPO's and TRPO's: CPU
# profile, 300k steps, seeds 0-2 over 1,000 episodes: SR@5 0.396 / 0.492 / 0.442 -> 0.602 /
# 0.713 / 0.681, SR@20 0.79-0.81 -> 0.81-0.82 (docs/bench/offpolicy_goal_base/); GPU profile
# (H200, 10 seeds in one program, 5M steps): SR@5 0.759 -> 0.765 mean, each seed 0.756-0.762
# -> 0.763-0.770 (the mjx sac_env2 cell before and after:
# git show df3dcbd:docs/results/mjx/sac_env2/).
# Then 1 per step within 5 mm on top of -d (distance_bonus) at gamma 0.98 (was -d at 0.95), as
# TD3's: GPU profile (H200, 10 seeds in one program, 1,000 episodes a seed, commit df3dcbd):
# SR@5 mean 0.765 -> 0.96, SR@20 0.94 -> 0.98 (docs/bench/smoothing_h200/call1_gpu.txt);
# CPU profile, seeds 0-2: SR@5 0.602 / 0.713 / 0.681 -> 0.576 / 0.729 / 0.852
# (docs/bench/offpolicy_bonus/). The mjx sac_env2 cell (H200, seeds 0-9 in one program): SR@5
# mean 0.963, every seed 0.956-0.970; at the CPU profile 0.684 / min 0.574
# (docs/bench/mjx_env2_cpu_profile/sac_env2_b98/), and 0.909 / 0.894 at the profile's fewer
# gradient steps, 1M steps and 128x128 (train/platform.py; .../sac_env2_g1_1m_h128/).
WidowxReach-Random-v0:
  obs: goal_base
  reward: distance_bonus
  sparse_threshold: 0.005
  gamma: 0.98
  total_steps: 5000000

# On a machine without a GPU (or with --platform cpu) train/platform.py's CPU_PROFILE
# applies on top: the CPU sizes and step budgets (its comments say what they were measured
# against).
