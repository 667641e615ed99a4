"""The task's command rules, written once for NumPy and JAX (``xp=numpy`` or ``jax.numpy``).

* an action in [-1, 1] moves each joint target by at most its per-step bound (times the env's
  action scale, ``step``), and targets stay inside the joint-target limits;
* a target whose end effector leaves the workspace box is refused (``in_box``), and
  ``Move.overshoot`` says by how far;
* joints live on the servos' tick grid, ``base + k * size`` (``tick_grid``, ``quantize``).

``apply_action`` is the action rule, the one function the JAX env (with
``jax.numpy`` inside the jitted step), the Gymnasium forms and ``hardware.safety.Safety`` (NumPy,
on the robot PC) call, so simulator and arm share one definition (``tests/test_hardware_rules.py``
pins the two array modules and the three callers together).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from hardware import widowx


def step(targets, action, bounds, scale=1.0):
    """``targets + action * bounds * scale``: the unclipped move an action asks for."""
    return targets + action * (bounds * scale)


def in_box(points, low, high, xp=np):
    """Whether points (..., 3) lie inside the box [low, high] (both faces included)."""
    return xp.all((points >= low) & (points <= high), axis=-1)


class Limits(NamedTuple):
    """What a command may do: per-step bounds, joint-target limits and the workspace box."""

    bounds: Any
    low: Any
    high: Any
    workspace_low: Any
    workspace_high: Any


class Move(NamedTuple):
    """An action's outcome: the next targets and what the rule did on the way."""

    target: Any  # ``proposal`` if accepted, else the previous targets
    proposal: Any  # the targets the action asked for after clipping (and ``snap``)
    accepted: Any  # the proposal's end effector lies inside the workspace box
    overshoot: Any  # how far (m) the proposal's end effector lies outside the box (0 inside)


def apply_action(
    targets,
    action,
    limits: Limits,
    end_effector: Callable,
    scale=1.0,
    xp=np,
    *,
    snap: Callable | None = None,
    clip_action: bool = True,
    clip_targets: bool = True,
    check_workspace: bool = True,
) -> Move:
    """The action rule: ``targets`` moved by ``action`` (in [-1, 1], times the per-step bounds and
    ``scale``), clipped to the target limits, then refused (the previous targets kept) when
    ``end_effector`` of the proposal leaves the workspace box.

    ``snap`` (the robot PC's tick rounding) acts on the proposal before the workspace check;
    the three switches exist for the robot config alone (the simulators keep every rule on).
    """
    proposal = step(
        targets, xp.clip(action, -1.0, 1.0) if clip_action else action, limits.bounds, scale
    )
    if clip_targets:
        proposal = xp.clip(proposal, limits.low, limits.high)
    if snap is not None:
        proposal = snap(proposal)
    if not check_workspace:
        inside = xp.ones(proposal.shape[:-1], bool)
        return Move(proposal, proposal, inside, xp.zeros(proposal.shape[:-1]))
    ee = end_effector(proposal)
    accepted = in_box(ee, limits.workspace_low, limits.workspace_high, xp)
    outside = ee - xp.clip(ee, limits.workspace_low, limits.workspace_high)
    overshoot = xp.sqrt(xp.sum(outside**2, axis=-1))
    return Move(xp.where(accepted[..., None], proposal, targets), proposal, accepted, overshoot)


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
