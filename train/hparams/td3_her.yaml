# TD3+HER hyperparameters (RL-Zoo style): `default`, then `<env>`, then `<env>/<obs>`.
# Keys are RunConfig fields, env options or OffPolicyConfig fields (train/offpolicy.py).
# gamma 0.95, reward_scale 10 and lr 1e-3 are the TD3/SAC+HER values, not tuned for TD3+HER:
# short CPU runs (16 envs, grad_steps 4, collect_steps 2, 64x64, noise 0.3) stay at deterministic
# SR@50 ~0.06 on Env2 after 24k steps and 0.0 on Env1 after 16k (tests/test_offpolicy.py, xfail).
# The parallel-env, batch and UTD settings are a GPU scale-up.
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
  her_strategy: future
  her_k: 4

WidowxReach-Fixed-v0:
  obs: dict
  total_steps: 2000000

WidowxReach-Random-v0:
  obs: dict
  total_steps: 5000000
