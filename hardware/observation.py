"""Observation layouts (docs/reference.md#task), built in NumPy exactly as the simulators do.

* ``paper``: the study's 9 values ``[x_e, y_e, z_e, θ1..θ5, gripper]`` (no goal);
* ``goal``: ``paper`` + goal xyz + (end effector − goal), 15 values;
* ``goal_base``: ``goal`` with both goal vectors turned into the base's frame (rotated by −θ1
  about z: x points where the arm faces), 15 values. A goal behind the arm then reads as one
  and moves to the front as the base turns, so turning to it is the same law for every goal;
  in the world frame the policy must learn that rotation itself (docs/benchmarks.md);
* ``dict``: ``observation`` (paper), ``achieved_goal`` (end effector), ``desired_goal``;
  policies read it flattened in sorted key order (as SB3's ``CombinedExtractor`` does);
* ``dict_base``: the same dict, which HER relabels and rewards in the world frame, read by the
  policy as ``goal_base`` built from its end effector, joints and desired goal, so a relabelled
  goal is turned into the base's frame of the step it is read at.
"""

from __future__ import annotations

import functools

import numpy as np

from hardware.kinematics import end_effector

MEMBERS = {
    "end_effector": 3,  # x_e, y_e, z_e (m)
    "joints": 6,  # θ1..θ5 (rad), gripper opening (m)
    "goal": 3,  # goal xyz (m)
    "offset": 3,  # end effector − goal (m)
    "base_goal": 3,  # the goal in the base's frame
    "base_offset": 3,  # end effector − goal in the base's frame
}
"""Every vector an observation is made of, and its size."""
PAPER = ("end_effector", "joints")
GOAL_DICT = {"achieved_goal": ("end_effector",), "desired_goal": ("goal",), "observation": PAPER}
"""The Gymnasium goal-env dict that HER relabels."""
LAYOUTS: dict[str, tuple[str, ...] | dict[str, tuple[str, ...]]] = {
    "paper": PAPER,
    "goal": (*PAPER, "goal", "offset"),
    "goal_base": (*PAPER, "base_goal", "base_offset"),
    "dict": GOAL_DICT,
    "dict_base": GOAL_DICT,  # the same arrays; READ_AS says how its policy reads them
}
"""Each layout's members in order (a dict layout: each key's members); the one definition that
the robot PC, the JAX env and the Gymnasium forms build and size observations from."""
DICT_LAYOUTS = tuple(name for name, spec in LAYOUTS.items() if isinstance(spec, dict))
READ_AS = {"dict_base": "goal_base"}
"""The flat layout a dict layout's policy reads, where it is not the dict's own values."""


def check_layout(layout: str) -> None:
    if not isinstance(layout, str) or layout not in LAYOUTS:
        raise ValueError(f"unknown observation layout {layout!r}; choose one of {tuple(LAYOUTS)}")


def member_sizes(layout: str) -> int | dict[str, int]:
    """A layout's size, or for a dict layout each key's size."""
    check_layout(layout)
    spec = LAYOUTS[layout]
    if isinstance(spec, dict):
        return {key: sum(MEMBERS[m] for m in names) for key, names in spec.items()}
    return sum(MEMBERS[m] for m in spec)


def _input_size(layout: str) -> int:
    size = member_sizes(READ_AS.get(layout, layout))
    return sum(size.values()) if isinstance(size, dict) else size


SIZES = {layout: _input_size(layout) for layout in LAYOUTS}
"""Each layout's length as a policy reads it (``policy_input``)."""


def base_frame(theta1, xp=np):
    """The map of world vectors (..., 3) into the frame of a base turned by ``theta1`` (..., 1)."""
    c, s = xp.cos(theta1), xp.sin(theta1)

    def turn(v):
        x, y = v[..., :1], v[..., 1:2]
        return xp.concatenate([c * x + s * y, c * y - s * x, v[..., 2:3]], axis=-1)

    return turn


def assemble(layout: str, ee, joints, goal, xp=np):
    """A layout's observation from end effector, six joint values and goal (NumPy or JAX)."""
    turn = functools.cache(lambda: base_frame(joints[..., :1], xp))
    members = {
        "end_effector": lambda: ee,
        "joints": lambda: joints,
        "goal": lambda: goal,
        "offset": lambda: ee - goal,
        "base_goal": lambda: turn()(goal),
        "base_offset": lambda: turn()(ee - goal),
    }

    def join(names):
        if len(names) == 1:
            return members[names[0]]()
        return xp.concatenate([members[name]() for name in names], axis=-1)

    spec = LAYOUTS[layout]
    if isinstance(spec, dict):
        return {key: join(names) for key, names in spec.items()}
    return join(spec)


def build(layout: str, joints: np.ndarray, goal: np.ndarray, ee: np.ndarray | None = None):
    """Observation for six joint values (five arm joints + gripper) and a goal."""
    check_layout(layout)
    joints = np.asarray(joints, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    ee = end_effector(joints) if ee is None else np.asarray(ee, dtype=np.float64)
    return assemble(layout, ee, joints, goal)


def policy_input(layout: str, obs, xp=np):
    """What a policy of ``layout`` reads of an observation (NumPy or JAX): a flat layout's array;
    ``dict``'s values in sorted key order; ``dict_base`` as ``goal_base``, built from the dict."""
    check_layout(layout)
    if layout in READ_AS:
        if not isinstance(obs, dict):
            raise TypeError(f"a {layout!r} observation is the dict the env gives, not an array")
        joints = obs["observation"][..., MEMBERS["end_effector"] :]
        return assemble(READ_AS[layout], obs["achieved_goal"], joints, obs["desired_goal"], xp)
    if isinstance(obs, dict):
        return xp.concatenate([xp.asarray(obs[k]) for k in sorted(obs)], axis=-1)
    return xp.asarray(obs)
