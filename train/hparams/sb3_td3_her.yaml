# SB3 td3_her (train/sb3.py): HerReplayBuffer on the dict (goal env) layout, 4 future goals,
# one env, VecNormalize, as the study's HER runs.
default:
  obs: dict
  num_envs: 1
  normalize: true
  n_sampled_goal: 4
  goal_selection_strategy: future
  learning_starts: 1000
  buffer_size: 200000
  total_steps: 200000
