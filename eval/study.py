"""The study's published results (docs/reference.md#study-results), as data.

``STUDY[env][algorithm]`` holds ``return``, ``success_<X>mm`` at 50/20/10/5 mm and
``train_wall_s`` (``None`` for the random policy, which is not trained).
"""

from __future__ import annotations

ENV1 = "WidowxReach-Fixed-v0"
ENV2 = "WidowxReach-Random-v0"
ENV_LABELS = {ENV1: "Env1 (fixed goal)", ENV2: "Env2 (random goal)"}

COLUMNS = ("return", "success_50mm", "success_20mm", "success_10mm", "success_5mm", "train_wall_s")

ALGORITHM_NAMES = {
    "a2c": "A2C",
    "acktr": "ACKTR",
    "ddpg": "DDPG",
    "ppo": "PPO",
    "sac": "SAC",
    "td3": "TD3",
    "trpo": "TRPO",
    "sac_her": "SAC+HER",
    "td3_her": "TD3+HER",
    "random": "random",
}
"""Our algorithm names -> the study's row names."""

_ROWS = {  # algorithm: (Env1 row, Env2 row), values in COLUMNS order
    "A2C": ((-0.30, 0.94, 0.26, 0.04, 0.01, 55), (-1.49, 0.03, 0, 0, 0, 72)),
    "ACKTR": ((-0.13, 1.0, 0.99, 0.73, 0.20, 55), (-1.64, 0.04, 0, 0, 0, 74)),
    "DDPG": ((-0.29, 0.90, 0.30, 0.20, 0, 635), (-1.94, 0.02, 0, 0, 0, 523)),
    "PPO": ((-0.14, 1.0, 0.71, 0.41, 0.08, 65), (-2.54, 0.04, 0, 0, 0, 68)),
    "SAC": ((-0.18, 1.0, 0.60, 0.10, 0.10, 974), (-2.59, 0.02, 0, 0, 0, 1064)),
    "TD3": ((-0.12, 1.0, 1.0, 1.0, 0.50, 713), (-2.19, 0.03, 0, 0, 0, 784)),
    "TRPO": ((-0.12, 1.0, 1.0, 0.81, 0.22, 267), (-1.43, 0.05, 0, 0, 0, 192)),
    "SAC+HER": ((-0.15, 1.0, 0.80, 0.50, 0, 1097), (-0.27, 0.67, 0.10, 0.01, 0, 1286)),
    "TD3+HER": ((-0.20, 0.80, 0.70, 0.10, 0, 984), (-0.32, 0.64, 0.17, 0.03, 0.01, 981)),
    "random": ((-2.98, 0, 0, 0, 0, None), (-1.68, 0.05, 0, 0, 0, None)),
}

STUDY: dict[str, dict[str, dict]] = {
    env: {algo: dict(zip(COLUMNS, rows[i], strict=True)) for algo, rows in _ROWS.items()}
    for i, env in enumerate((ENV1, ENV2))
}


def study_name(algorithm: str) -> str:
    """The study's row name for one of our algorithm names, JAX or SB3 (``sb3_td3`` -> TD3);
    the name itself when the study has no such row."""
    return ALGORITHM_NAMES.get(algorithm.removeprefix("sb3_"), algorithm)
