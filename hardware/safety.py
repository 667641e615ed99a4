"""The safety layer every goal command passes through before it reaches the servo bus.

Rules (docs/reference.md#task), all on by default and switchable only in the robot config:

1. actions are finite and in [-1, 1] (NaN counts as 0), scaled by the per-step bounds;
2. new targets are clipped to the joint-target limits;
3. a target whose NumPy-FK end effector leaves the workspace box is rejected: joints stay.

With a ``TickMap`` the rules are applied to the quantized targets the servos will be sent,
so tick rounding can never push a command past a limit, the box or the per-step bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hardware import rules, widowx
from hardware.config import RobotConfig
from hardware.kinematics import end_effector


class SafetyError(RuntimeError):
    """A pose (the reset pose) that the safety rules refuse outright."""


class StopCondition(SafetyError):
    """What the arm reports (or the policy outputs) is not safe to go on with."""


@dataclass(frozen=True)
class Command:
    """A checked command: the joint targets to send and what the safety layer did."""

    target: np.ndarray
    clipped: bool  # the action or the targets had to be clipped
    rejected: bool  # the workspace rule kept the previous targets


LIMIT_FIELDS = ("action_bounds", "target_low", "target_high", "workspace_low", "workspace_high")
"""The robot config's fields that make ``hardware.rules.Limits``, in its order."""


class Safety:
    """Turns (current targets, policy action in [-1, 1]) into a safe next target."""

    def __init__(self, config: RobotConfig, ticks=None):
        self.config = config
        self.ticks = ticks
        self.limits = rules.Limits(
            *(np.asarray(getattr(config, name), dtype=np.float64) for name in LIMIT_FIELDS)
        )

    def inside(self, ee: np.ndarray) -> bool:
        return bool(rules.in_box(ee, self.limits.workspace_low, self.limits.workspace_high))

    def command(self, target: np.ndarray, action: np.ndarray, scale: float = 1.0) -> Command:
        """Next targets from ``target`` (a previously sent, safe command) and ``action``:
        ``hardware.rules.apply_action``, the simulators' rule, on the quantized targets.

        ``scale`` is the env's action scale (<= 1) the policy was trained with.
        """
        c = self.config
        target = np.asarray(target, dtype=np.float64)
        raw = np.asarray(action, dtype=np.float64)
        raw = np.nan_to_num(raw, nan=0.0, posinf=1e9, neginf=-1e9)

        def snap(proposal):
            proposal = self.ticks.quantize(proposal)
            if c.clip_actions:  # rounding may add half a tick: step back one tick toward target
                step = proposal - target
                over = np.abs(step) > self.limits.bounds * scale + 1e-12
                back = np.sign(step) * self.ticks.resolution
                proposal = np.where(over, proposal - back, proposal)
            return proposal

        move = rules.apply_action(
            target,
            raw,
            self.limits,
            end_effector,
            scale,
            snap=None if self.ticks is None else snap,
            clip_action=c.clip_actions,
            clip_targets=c.clip_joints,
            check_workspace=c.check_workspace,
        )
        wanted = rules.step(target, raw, self.limits.bounds, scale)
        clipped = bool(np.any(np.abs(move.proposal - wanted) > 1e-9))
        return Command(move.target, clipped, not bool(move.accepted))

    def check_pose(self, pose) -> np.ndarray:
        """The quantized ``pose`` if it is inside the joint limits and the workspace."""
        pose = np.asarray(pose, dtype=np.float64)
        if self.ticks is not None:
            pose = self.ticks.quantize(pose)
        low, high = self.limits.low, self.limits.high
        if np.any(pose < low - 1e-12) or np.any(pose > high + 1e-12):
            raise SafetyError(f"pose {pose.round(4)} lies outside the joint-target limits")
        ee = end_effector(pose)
        if self.config.check_workspace and not self.inside(ee):
            raise SafetyError(
                f"pose {pose.round(4)} puts the end effector at {ee.round(4)}, "
                "outside the workspace box"
            )
        return pose


class Monitor:
    """Plausibility and tracking checks on the present positions the servos report.

    ``plausible``: every joint inside its target limits widened by ``safety.position_margin``
    (a reading outside is a miscalibrated servo or a corrupt packet, not a pose). ``track``:
    a joint further than ``safety.tracking_error`` from its last command for
    ``safety.tracking_steps`` steps in a row is blocked, jammed or has lost torque.
    """

    def __init__(self, config: RobotConfig):
        margin = np.asarray(config.position_margin, dtype=np.float64)
        self.low = np.asarray(config.target_low, dtype=np.float64) - margin
        self.high = np.asarray(config.target_high, dtype=np.float64) + margin
        self.bound = np.asarray(config.tracking_error, dtype=np.float64)
        self.steps = config.tracking_steps
        self.count = 0

    def plausible(self, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=np.float64)
        bad = ~np.isfinite(q) | (q < self.low) | (q > self.high)
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise StopCondition(
                f"{widowx.ACTUATED[j]} reads {q[j]:.4f}, outside {self.low[j]:.4f}.."
                f"{self.high[j]:.4f} (target limits +- safety.position_margin): check that "
                f"servo's calibration (servos[].offset, inverted, gripper.ticks) and its cable"
            )

    def track(self, q: np.ndarray, command: np.ndarray) -> None:
        """Count the steps in a row with a joint too far from ``command`` (the last sent)."""
        error = np.abs(np.asarray(q, dtype=np.float64) - command)
        far = error > self.bound
        self.count = self.count + 1 if far.any() else 0
        if self.count >= self.steps:
            names = [widowx.ACTUATED[j] for j in np.flatnonzero(far)]
            raise StopCondition(
                f"{', '.join(names)} stayed further than safety.tracking_error from the "
                f"command for {self.count} steps (errors {error[far].round(4).tolist()}): "
                f"check for a collision or a jam, the supply, or raise control.moving_speed"
            )

    def reset(self) -> None:
        self.count = 0
