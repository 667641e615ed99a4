# TD3 hyperparameters (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options or TD3Config fields (train/offpolicy.py).
# gamma 0.95, reward_scale 10 and lr 1e-3 come from short CPU runs (16 envs, grad_steps 4,
# 64x64, noise 0.3: Env1 goal obs SR@50 1.0 from 9.6k steps); with the -d reward and action_l2
# below, Env2 goal obs reaches SR@50 0.89 / SR@20 0.55 after 32k steps (0.45 / 0.03 without).
# The parallel-env, batch and UTD settings are their GPU scale-up.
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

WidowxReach-Fixed-v0:
  obs: goal
  total_steps: 2000000

# Env2: the goal in the base's frame (goal_base, was goal), as PPO's and TRPO's: CPU profile,
# 500k steps, seeds 0-2 over 1,000 episodes: SR@5 0.460 / 0.527 / 0.537 -> 0.712 / 0.726 / 0.720,
# SR@20 0.786 / 0.805 / 0.806 -> 0.815 / 0.811 / 0.812 (docs/bench/offpolicy_goal_base/).
# Then 1 per step within 5 mm on top of -d (distance_bonus) and gamma 0.98 (was -d at 0.95): at
# 0.95 hovering over a low goal behind the arm (the lean-back optimum) is worth more than the
# ~60 steps of turning the base to it, which a bonus paid after the turn outweighs at 0.98.
# CPU profile, seeds 0-2 over 1,000 episodes: SR@5 0.712 / 0.726 / 0.720 -> 0.798 / 0.739 /
# 0.818, SR@20 0.81 -> 0.93 / 0.89 / 0.94; the bonus at 0.95: SR@5 0.797 / 0.750 / 0.765, SR@20
# 0.79-0.88; 900k steps instead of 500k: no gain (docs/bench/offpolicy_bonus/). The mjx cell,
# seeds 0-9 in one program: SR@5 mean 0.711 / min 0.651 -> 0.822 / 0.757, SR@20 0.81 -> 0.94.
WidowxReach-Random-v0:
  obs: goal_base
  reward: distance_bonus
  sparse_threshold: 0.005
  gamma: 0.98
  total_steps: 5000000

# On a machine without a GPU (or with --platform cpu) train/platform.py's CPU_PROFILE
# applies on top: the CPU sizes and step budgets (its comments say what they were measured
# against).
