# DDPG hyperparameters (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options or DDPGConfig fields (train/offpolicy.py).
# gamma 0.95, reward_scale 10 and lr 1e-3 come from short CPU runs (16 envs,
# UTD 4, 64x64: Env1 SR@50 1.0 and SR@20 ~1.0 after ~15k steps); the parallel-env, batch and
# UTD settings are their GPU scale-up.
# reward -d (not the study's -d², which evaluation still scores): near the goal -d² differs by
# less than the critic's fitting error, so SAC/TD3 stalled at ~5 cm; -d keeps a constant slope
# (CPU, 16 envs, 32k steps, Env2 goal obs: TD3 SR@50 0.45 -> 0.86, SAC 0.81 -> 0.89).
# action_l2 0.01 (pre-tanh L2 cost) keeps the deterministic actor out of tanh saturation: without it
# |pre-tanh| grew to 6.8 with 68 % of actions at ±1 after 32k steps (bang-bang); with it |u| ~ 1.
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
  exploration_noise: 0.3
  n_critics: 1
  policy_delay: 1
  target_noise: 0.0
  actor_lr: 0.001
  critic_lr: 0.001
  tau: 0.005
  reward: distance
  action_l2: 0.01

WidowxReach-Fixed-v0:
  obs: goal
  total_steps: 2000000

# Env2: the goal in the base's frame (goal_base) and 1 per step within 5 mm on top of -d
# (distance_bonus) at gamma 0.98 (was goal, -d, 0.95), as TD3's: GPU profile (H200, 10 seeds in
# one program, 1,000 episodes a seed, commit 1851c0e): SR@5 mean 0.76 (the mjx cell before,
# every seed 0.755-0.772) -> 0.950, min 0.915, SR@20 0.97 (docs/bench/smoothing_h200/). At the
# CPU profile (300k steps, 128x128) it is not a gain: seeds 0-2 SR@5 0.578 / 0.584 / 0.641 ->
# 0.566 / 0.552 / 0.518 (docs/bench/offpolicy_bonus/).
WidowxReach-Random-v0:
  obs: goal_base
  reward: distance_bonus
  sparse_threshold: 0.005
  gamma: 0.98
  total_steps: 5000000

# On a machine without a GPU (or with --platform cpu) train/platform.py's CPU_PROFILE
# applies on top: the CPU sizes and step budgets (its comments say what they were measured
# against).
