"""The tiny PPO settings the run-directory tests train with (``--set`` items)."""

CHUNK = 16 * 8 * 2  # env steps per chunk: num_envs × rollout_len × updates_per_chunk
TINY = [
    "num_envs=16",
    "rollout_len=8",
    "minibatches=2",
    "epochs=2",
    "updates_per_chunk=2",
    "hidden=16,16",
    "eval_episodes=4",
    "lr_schedule=constant",
]
