# JAX TRPO (train/trpo.py) per env (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options or TRPOConfig fields (learning_rate is the value
# network's Adam rate). Trains on -d (evaluation scores the study's -d²); 16 envs x 64 steps
# per update (CPU, 4 seeds: SR@5 1.00 after 100k steps; docs/benchmarks.md).
default:
  num_envs: 16
  rollout_len: 64
  hidden: [64, 64]
  max_kl: 0.01
  learning_rate: 0.001
  init_log_std: -1.0
  reward: distance
  total_steps: 400000

WidowxReach-Fixed-v0:
  obs: paper

# Env2: CPU, 2 seeds x 2M: SR@50 0.90, SR@5 0.46, still rising; 1 seed x 5M: 0.99 / 0.78 (with
# distance_bonus 0.82 / 0.57, so -d stays). The goal in the base's frame (goal_base) reaches the
# goals behind the arm (5M, seeds 0 and 1 over 1000 episodes: SR@50 0.94 / 0.93 -> 1.00 / 1.00,
# SR@5 0.66 / 0.72 -> 0.89 / 0.91; docs/benchmarks.md).
# Then 1 per step within 5 mm on top of -d (distance_bonus) at gamma 0.98 (was -d at 0.99; the
# discount that lets the bonus pay after turning the base round to a goal behind the arm), and
# init_log_std -0.5 (was -1.0): more exploration before a seed commits to the lean-back optimum.
# CPU profile, the mjx cell (seeds 0-9 in one program, 1,000 episodes a seed): SR@5 mean 0.847 /
# min 0.482 (docs/bench/mjx_env2_cpu_profile/trpo_env2/; the GPU cell 0.887 / 0.764, git show
# ae51800:docs/results/mjx/trpo_env2/eval.json) -> 0.919 / 0.838; the bonus alone 0.883 /
# 0.481 (.../trpo_env2_b98/). Inside 5 mm the bonus pays the same at 4.9 mm as at 0: SR@2
# 0.77 -> 0.05.
WidowxReach-Random-v0:
  obs: goal_base
  reward: distance_bonus
  sparse_threshold: 0.005
  gamma: 0.98
  init_log_std: -0.5
  total_steps: 5000000
