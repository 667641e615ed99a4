"""Observation layouts (docs/reference.md#task), built in NumPy exactly as the simulators do.

* ``paper``: the study's 9 values ``[x_e, y_e, z_e, θ1..θ5, gripper]`` (no goal);
* ``goal``: ``paper`` + goal xyz + (end effector − goal), 15 values;
* ``goal_base``: ``goal`` with both goal vectors turned into the base's frame (rotated by −θ1
  about z: x points where the arm faces), 15 values. A goal behind the arm then reads as one
  and moves to the front as the base turns, so turning to it is the same law for every goal;
  in the world frame the policy must learn that rotation itself (docs/benchmarks.md);
* ``dict``: ``observation`` (paper), ``achieved_goal`` (end effector), ``desired_goal``;
  policies read it flattened in sorted key order (as SB3's ``CombinedExtractor`` does).
"""

from __future__ import annotations

import numpy as np

from hardware.kinematics import end_effector

LAYOUTS = ("paper", "goal", "goal_base", "dict")
SIZES = {"paper": 9, "goal": 15, "goal_base": 15, "dict": 15}


def check_layout(layout: str) -> None:
    if layout not in LAYOUTS:
        raise ValueError(f"unknown observation layout {layout!r}; choose one of {LAYOUTS}")


def base_frame(theta1, xp=np):
    """The map of world vectors (..., 3) into the frame of a base turned by ``theta1`` (..., 1)."""
    c, s = xp.cos(theta1), xp.sin(theta1)

    def turn(v):
        x, y = v[..., :1], v[..., 1:2]
        return xp.concatenate([c * x + s * y, c * y - s * x, v[..., 2:3]], axis=-1)

    return turn


def assemble(layout: str, ee, joints, goal, xp=np):
    """A layout's observation from end effector, six joint values and goal (NumPy or JAX)."""
    paper = xp.concatenate([ee, joints], axis=-1)
    if layout == "paper":
        return paper
    if layout == "goal":
        return xp.concatenate([paper, goal, ee - goal], axis=-1)
    if layout == "goal_base":
        turn = base_frame(joints[..., :1], xp)
        return xp.concatenate([paper, turn(goal), turn(ee - goal)], axis=-1)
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
