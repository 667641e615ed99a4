"""Write a trained agent (JAX or SB3) to the robot-PC policy file (``hardware.policy``), and
record the evaluation of the written file in it."""

from __future__ import annotations

from pathlib import Path

from hardware import widowx
from hardware.policy import Policy, save_policy
from mjx_reach.registry import env_config
from train.common import PolicyExport
from train.normalization import export_meta


def env_settings(env_name: str, env_kwargs: dict) -> dict:
    """Everything the robot PC must know of the env a policy was trained for."""
    cfg = env_config(env_name, **env_kwargs)
    return {
        "name": env_name,
        **cfg.to_dict(),
        "action_bounds": list(widowx.ACTION_BOUNDS),
        "target_low": list(widowx.TARGET_LOW),
        "target_high": list(widowx.TARGET_HIGH),
        "workspace_low": list(widowx.WORKSPACE_LOW),
        "workspace_high": list(widowx.WORKSPACE_HIGH),
        "goal_low": list(widowx.GOAL_LOW),
        "goal_high": list(widowx.GOAL_HIGH),
        "reset_pose": list(widowx.RESET_POSE),
    }


def export_policy(
    path: Path,
    policy: PolicyExport,
    *,
    algorithm: str,
    seed: int,
    env_name: str,
    env_kwargs: dict,
    metrics: dict | None = None,
) -> Path:
    """Save ``policy`` with the env settings, algorithm, seed and metrics it came from."""
    env = env_settings(env_name, env_kwargs)
    meta = {
        "algorithm": algorithm,
        "seed": seed,
        "activation": policy.activation,
        "squash": policy.squash,
        "obs_layout": env["obs"],
        "obs_norm": export_meta(policy.normalize),
        "env": env,
        "metrics": metrics or {},
    }
    return save_policy(path, policy.layers, policy.obs_mean, policy.obs_var, meta)


def record_metrics(path: Path, policy: Policy, metrics: dict) -> Path:
    """Rewrite the file ``policy`` was loaded from with ``metrics`` (its evaluation) in its
    ``meta``: the same arrays, so the metrics are those of what the file holds."""
    meta = {**policy.meta, "metrics": metrics}
    return save_policy(path, policy.layers, policy.obs_mean, policy.obs_var, meta)
