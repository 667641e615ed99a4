# TD3+HER hyperparameters (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options or TD3HERConfig fields (train/offpolicy.py).
# gamma 0.95, reward_scale 10 and lr 1e-3 are the TD3/SAC+HER values. Short CPU runs (16 envs,
# grad_steps 4, collect_steps 1, 64x64, noise 0.3, the -d reward and action_l2 below): Env2
# deterministic SR@50 0.88 / SR@20 0.70 after 32k steps; Env1 SR@20 1.0 after 20k.
# The parallel-env, batch and UTD settings are a GPU scale-up.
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
  target_noise: 0.2
  noise_clip: 0.5
  policy_delay: 2
  actor_lr: 0.001
  critic_lr: 0.001
  tau: 0.005
  reward: distance
  action_l2: 0.01
  her_strategy: future
  her_k: 4

# Env1: her_goal_stats. The fixed goal has no spread, so its statistics alone normalised every
# relabelled goal to the clip; counted with the hindsight goals (at weight her_k) they do not.
# CPU profile, 10 seeds in one program, 1000 episodes a seed (2-core CPU, 2026-12-20): SR@5
# 0.50 -> 1.00, final distance 1.1-22.4 mm -> 0.7-1.8 mm (docs/bench/her_goal_stats/).
WidowxReach-Fixed-v0:
  obs: dict
  total_steps: 2000000
  her_goal_stats: true

# Env2: the sparse 5 mm reward and gamma 0.98. Under -d (or the study's -d²) turning the base
# ~180° to a low goal behind the arm scores no better than hovering ~6 cm above it with the
# shoulder tilted back, so the agent settles there; a -1 per step until within 5 mm makes the
# reach worth it (CPU, 2 seeds x 600k steps: SR@20 0.79 -> 0.95, SR@5 0.70 -> 0.71; H100:
# SR@20 >= 0.95 and SR@5 >= 0.8 after 3.8 s of training, SR@20 >= 0.95 not in 60 s on -d;
# docs/benchmarks.md).
# 10M steps at the GPU profile (was 5M; training success was still rising at 5M): the mjx
# cell (H200, 10 seeds in one program, 1,000 episodes a seed): SR@5 mean 0.880 / min 0.834 ->
# 0.937 / 0.926, every seed 0.926-0.947, SR@20 0.95 -> 0.97 (the cell before:
# git show c390f18:docs/results/mjx/td3_her_env2/eval.json).
# obs dict_base (was dict): the networks read the goal in the base's frame (goal_base, as SAC's,
# TD3's, PPO's and TRPO's), built from the dict after HER relabels it in the world frame.
# GPU profile (H100, seeds 0-9 in one program, 1,000 episodes a seed): SR@5 mean / min
# 0.937 / 0.926 (the dict cell, H200) -> 0.959 / 0.945, every seed 0.945-0.967 (docs/bench/her_dict_base_gpu/).
WidowxReach-Random-v0:
  obs: dict_base
  total_steps: 10000000
  reward: sparse
  sparse_threshold: 0.005
  gamma: 0.98

# On a machine without a GPU (or with --platform cpu) train/platform.py's CPU_PROFILE
# applies on top: the CPU sizes and step budgets (its comments say what they were measured
# against).
