# JAX A2C (train/a2c.py) per env (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options or A2CConfig fields. RMSprop and n-step returns
# (gae_lambda 1) as in Stable-Baselines. Trains on -d (evaluation scores the study's -d²);
# 16 envs: at a fixed step budget more, smaller updates learn faster; gamma 0.95 with lr 1.5e-3
# (CPU, 6 seeds: SR@5 1.00 at 200k steps; with gamma 0.99 half the seeds failed;
# docs/benchmarks.md, "PPO precision and the on-policy family").
default:
  num_envs: 16
  rollout_len: 5
  hidden: [64, 64]
  learning_rate: 0.0015
  gamma: 0.95
  init_log_std: -1.0
  reward: distance
  total_steps: 400000
  updates_per_chunk: 100  # 8,000 env steps a chunk: one checkpoint per chunk, not per 800 steps

WidowxReach-Fixed-v0:
  obs: paper

# Env2 (goal obs): 128 envs x 8 steps, Adam 1e-3, GAE 0.95 and normalised advantages
# (CPU, 30M steps, ~4 min on 2 cores: SR@50 0.91, SR@5 0.72; the Env1 settings at 5M: SR@50 0.15;
# with only GAE and normalised advantages added, 10M: 0.73; docs/benchmarks.md).
# Then PPO's Env2 reward (goal_base, the 5 mm bonus at gamma 0.98, ent_coef 0.01) with
# bound_coef 1.0: without the bound penalty three seeds of ten commit to the lean-back optimum
# with the shoulder's mean at -3.5..-5.9, beyond the clip, where its gradient vanishes. The mjx
# cell (CPU, seeds 0-9 in one program, 1,000 episodes a seed): SR@5 mean / min 0.743 / 0.683
# (goal, -d, gamma 0.95) -> 0.906 / 0.488, nine seeds at 0.94-0.97 and one still in the
# optimum; the same without bound_coef: 0.812 / 0.474 (docs/bench/a2c_bound/).
# hidden 128x128 (was 64x64): a seed of the 64x64 networks sometimes commits to that optimum by
# 3-7M steps, under the learning rate's linear decay. H100, seeds 0-19 then 0-49 in one program,
# 1,000 episodes a seed: 3 of 70 seeds stuck at 64x64, none at 128x128 (whose learning seeds end
# higher too, median 0.96 against 0.95; docs/bench/a2c_stuck_gpu/). The mjx cell (CPU, one core
# beside other cells, seeds 0-9): SR@5 mean / min 0.906 / 0.488 -> 0.963 / 0.956, every seed
# 0.956-0.971, SR@20 0.948 -> 0.990.
WidowxReach-Random-v0:
  obs: goal_base
  reward: distance_bonus
  sparse_threshold: 0.005
  gamma: 0.98
  ent_coef: 0.01
  bound_coef: 1.0
  num_envs: 128
  rollout_len: 8
  optimizer: adam
  learning_rate: 0.001
  gae_lambda: 0.95
  normalize_advantages: true
  hidden: [128, 128]
  total_steps: 30000000
