"""Observation layouts (docs/reference.md#task), built in NumPy exactly as the simulators do.

* ``paper``: the study's 9 values ``[x_e, y_e, z_e, θ1..θ5, gripper]`` (no goal);
* ``goal``: ``paper`` + goal xyz + (end effector − goal), 15 values;
* ``dict``: ``observation`` (paper), ``achieved_goal`` (end effector), ``desired_goal``;
  policies read it flattened in sorted key order (as SB3's ``CombinedExtractor`` does).
"""

from __future__ import annotations

import numpy as np

from hardware.kinematics import end_effector

LAYOUTS = ("paper", "goal", "dict")
SIZES = {"paper": 9, "goal": 15, "dict": 15}


def check_layout(layout: str) -> None:
    if layout not in LAYOUTS:
        raise ValueError(f"unknown observation layout {layout!r}; choose one of {LAYOUTS}")


def assemble(layout: str, ee, joints, goal, xp=np):
    """A layout's observation from end effector, six joint values and goal (NumPy or JAX)."""
    paper = xp.concatenate([ee, joints], axis=-1)
    if layout == "paper":
        return paper
    if layout == "goal":
        return xp.concatenate([paper, goal, ee - goal], axis=-1)
    return {"observation": paper, "achieved_goal": ee, "desired_goal": goal}


def build(layout: str, joints: np.ndarray, goal: np.ndarray, ee: np.ndarray | None = None):
    """Observation for six joint values (five arm joints + gripper) and a goal."""
    check_layout(layout)
    joints = np.asarray(joints, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    ee = end_effector(joints) if ee is None else np.asarray(ee, dtype=np.float64)
    return assemble(layout, ee, joints, goal)


def flatten(obs) -> np.ndarray:
    """A policy's input: the array itself, or a dict's values in sorted key order."""
    if isinstance(obs, dict):
        return np.concatenate([np.asarray(obs[k]) for k in sorted(obs)], axis=-1)
    return np.asarray(obs)
