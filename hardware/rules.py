"""The task's command rules, written once for NumPy and JAX (``xp=numpy`` or ``jax.numpy``).

* an action in [-1, 1] moves each joint target by at most its per-step bound (times the env's
  action scale), and targets stay inside the joint-target limits (``next_targets``);
* a target whose end effector leaves the workspace box is refused (``in_box``);
* joints live on the servos' tick grid, ``base + k * size`` (``tick_grid``, ``quantize``).

``mjx_reach.task`` calls these with ``jax.numpy`` inside the jitted env, ``hardware.safety`` and
``hardware.driver`` with NumPy on the robot PC, so simulator and arm share one definition
(``tests/test_hardware_rules.py`` pins the two array modules together).
"""

from __future__ import annotations

import numpy as np

from hardware import widowx


def step(targets, action, bounds, scale=1.0):
    """``targets + action * bounds * scale``: the unclipped move an action asks for."""
    return targets + action * (bounds * scale)


def next_targets(targets, action, bounds, low, high, scale=1.0, xp=np):
    """Targets after an action: the action clipped to [-1, 1], the targets to [low, high]."""
    return xp.clip(step(targets, xp.clip(action, -1.0, 1.0), bounds, scale), low, high)


def in_box(points, low, high, xp=np):
    """Whether points (..., 3) lie inside the box [low, high] (both faces included)."""
    return xp.all((points >= low) & (points <= high), axis=-1)


def tick_grid(
    servos=widowx.SERVOS, gripper_opening=widowx.GRIPPER_OPENING, gripper_ticks=(512, 812)
) -> tuple[np.ndarray, np.ndarray]:
    """(base, size) of the six DoFs' tick grids, ``ACTUATED`` order: joint = base + k * size.

    Arm joints: one tick is the model's ``rad_per_tick`` and 0 rad lies on a tick (a
    calibration offset shifts by whole ticks, so it keeps the grid); the gripper's opening is
    linear in its ticks from ``gripper_opening[0]`` at ``gripper_ticks[0]``.
    """
    by_dof = {s.dof: s for s in servos}
    (closed, opened), (t_closed, t_open) = gripper_opening, gripper_ticks
    size = [widowx.SERVO_MODELS[by_dof[d].model].rad_per_tick for d in widowx.ARM_JOINTS]
    size.append(abs(opened - closed) / abs(t_open - t_closed))
    base = [0.0] * len(widowx.ARM_JOINTS) + [closed]
    return np.asarray(base), np.asarray(size)


def quantize(joints, base, size, xp=np):
    """Joint values rounded to the nearest point of the tick grid."""
    return base + xp.round((joints - base) / size) * size
