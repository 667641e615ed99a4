"""Names of the training algorithms and where their trainers live (imported on demand)."""

from __future__ import annotations

import importlib

ALGOS = {
    "ppo": "train.ppo:PPO",
    "sac": "train.offpolicy:SAC",
    "td3": "train.offpolicy:TD3",
    "ddpg": "train.offpolicy:DDPG",
    "sac_her": "train.offpolicy:SACHER",
    "td3_her": "train.offpolicy:TD3HER",
}
"""JAX trainers on the MJX env. Other modules add SB3 baselines through ``train.sb3``."""


def trainer_class(name: str):
    """The trainer class of an algorithm, or an error listing the known ones."""
    if name not in ALGOS:
        raise ValueError(f"unknown algorithm {name!r}; choose one of: {', '.join(sorted(ALGOS))}")
    module, attr = ALGOS[name].split(":")
    return getattr(importlib.import_module(module), attr)
