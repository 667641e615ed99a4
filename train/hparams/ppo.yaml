# PPO hyperparameters per env (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options (reward, dynamics, ...) or PPOConfig fields.
# Env1 trains on -d (evaluation still scores the study's -d²): -d²'s slope vanishes near the
# goal and PPO stalled at centimetres (2-core CPU, 3 seeds x 2M steps: SR@5 0.00 on -d², 1.00
# on -d; docs/benchmarks.md "PPO precision").
default:
  num_envs: 128
  rollout_len: 32
  minibatches: 4
  epochs: 4
  hidden: [64, 64]
  learning_rate: 0.0003
  init_log_std: -1.0
  total_steps: 2000000

WidowxReach-Fixed-v0:
  obs: paper
  reward: distance

# Env2 (goal obs): -d without value clipping (clipping is absolute, and -d's returns are ~10x
# -d²'s), learning rate 1e-3 and gamma 0.95 (CPU, 2 seeds x 5M: SR@50 0.78 -> 0.91, SR@5
# 0.00 -> 0.73), plus 1 per step within 5 mm (distance_bonus): under -d alone hovering ~6 cm
# from a goal behind and low pays as well as turning the base to it (CPU, 5M: SR@5 0.73 ->
# 0.88 / 0.78 on seeds 0 / 1, SR@50 0.96 / 0.88; docs/benchmarks.md). The goal in the base's
# frame (goal_base) and an entropy bonus that keeps the log-std from collapsing lift goals behind
# the arm (CPU, 5M, seeds 0-3 over 1000 episodes: SR@5 0.85 / 0.82 / 0.76 / 0.77 -> 0.90 / 0.93 /
# 0.72 / 0.91, SR@50 ~0.9 -> 0.96 / 0.98 / 0.92 / 0.97). Then gamma 0.98 (was 0.95): the
# bonus comes after the ~60 steps of turning the base to a goal behind, 0.95^60 ~ 0.05 of it
# but 0.98^60 ~ 0.3; gamma 0.99 had put two of six seeds in the lean-back optimum. With it
# ent_coef 0.01 (was 0.005). CPU, 5M, seeds 0-9 in one program (the mjx cell) over 1000
# episodes: SR@5 mean 0.880 / min 0.734 -> 0.929 / 0.715 (nine seeds at 0.92-0.97, one still
# in the lean-back optimum); gamma 0.98 with ent_coef 0.005: 0.902 / 0.560; with 0.02: 0.850 /
# 0.418 (docs/bench/onpolicy_gamma/).
# Then init_log_std -0.5 (was -1.0), TRPO's fix for its lean-back seed: more exploration before
# a seed commits to hovering over a goal behind. The mjx cell (CPU, seeds 0-9 in one program,
# 1,000 episodes a seed): SR@5 mean 0.929 / min 0.715 -> 0.956 / 0.940, SR@20 0.965 -> 0.986
# (the cell before: git show 1851c0e:docs/results/mjx/ppo_env2/eval.json).
WidowxReach-Random-v0:
  obs: goal_base
  ent_coef: 0.01
  init_log_std: -0.5
  reward: distance_bonus
  sparse_threshold: 0.005
  clip_value: false
  learning_rate: 0.001
  gamma: 0.98
  total_steps: 5000000
