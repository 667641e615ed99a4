"""Servo ticks: the conversion between joint values and each servo's goal/present ticks.

Its own module so the robot config (which checks that the limits map inside every servo's tick
range) and the driver both use it without importing each other.
"""

from __future__ import annotations

import numpy as np

from hardware import widowx


class TickMap:
    """rad (m for the gripper) <-> ticks for the six DoFs, in ``widowx.ACTUATED`` order.

    Arm joint: ``tick = centre + offset + sign * q / rad_per_tick``. Gripper: linear from
    ``gripper_opening`` (closed, open) to ``gripper_ticks``. Goal ticks are clipped to the
    ticks that lie inside the joint limits, so rounding never leaves the limits.
    """

    def __init__(self, c):
        """``c``: a ``hardware.config.RobotConfig`` (its servos, gripper ticks and limits)."""
        self.order = [widowx.ACTUATED.index(s.dof) for s in c.servos]
        by_dof = {s.dof: s for s in c.servos}
        self.servos = [by_dof[d] for d in widowx.ACTUATED]
        self.ids = [s.id for s in self.servos]
        zero, scale, base = [], [], []
        for s in self.servos:
            model = widowx.SERVO_MODELS[s.model]
            if s.dof == "gripper":
                (closed, opened), (t_closed, t_open) = c.gripper_opening, c.gripper_ticks
                zero.append(t_closed)
                scale.append((opened - closed) / (t_open - t_closed))
                base.append(closed)
            else:
                zero.append(model.center + s.offset)
                scale.append((-1.0 if s.inverted else 1.0) * model.rad_per_tick)
                base.append(0.0)
        self.zero, self.scale, self.base = map(np.asarray, (zero, scale, base))
        self.resolution = np.abs(self.scale)
        ends = self.to_ticks_float(np.asarray([c.target_low, c.target_high]))
        self.tick_low = np.ceil(ends.min(axis=0) - 1e-9).astype(int)
        self.tick_high = np.floor(ends.max(axis=0) + 1e-9).astype(int)

    def to_ticks_float(self, q: np.ndarray) -> np.ndarray:
        return self.zero + (np.asarray(q, dtype=np.float64) - self.base) / self.scale

    def to_ticks(self, q: np.ndarray) -> np.ndarray:
        """Nearest ticks inside the joint limits."""
        ticks = np.rint(self.to_ticks_float(q)).astype(int)
        return np.clip(ticks, self.tick_low, self.tick_high)

    def from_ticks(self, ticks) -> np.ndarray:
        return self.base + (np.asarray(ticks, dtype=np.float64) - self.zero) * self.scale

    def quantize(self, q: np.ndarray) -> np.ndarray:
        """The joint values the servos will actually be sent for ``q``."""
        return self.from_ticks(self.to_ticks(q))
