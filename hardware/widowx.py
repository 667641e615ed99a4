"""WidowX MKII constants: the one source of truth for the simulators and the robot PC.

Everything here is plain Python data (docs/reference.md: robot, servos, task), so the robot PC
can import it with NumPy and the standard library only. The MuJoCo/PyBullet model files in
``models/`` are generated from these numbers (``python -m models.generate``) and the JAX env
reads them too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

ARM_JOINTS = ("joint_1", "joint_2", "joint_3", "joint_4", "joint_5")
GRIPPER_JOINTS = ("gripper_prismatic_joint_1", "gripper_prismatic_joint_2")
ACTUATED = ARM_JOINTS + ("gripper",)
"""The six commanded degrees of freedom: five arm joints then the gripper opening."""


@dataclass(frozen=True)
class Link:
    """One joint of the kinematic chain: ``parent -> child`` placed at ``xyz``/``rpy``."""

    joint: str
    kind: str  # "revolute" | "fixed" | "prismatic"
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float] | None
    limits: tuple[float, float] | None


# One row per joint, as in docs/reference.md's chain table.
# fmt: off
CHAIN = (
    Link("joint_1", "revolute", "arm_base_link", "shoulder_link",
         (0.0, 0.0, 0.125), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (-2.617, 2.617)),
    Link("joint_2", "revolute", "shoulder_link", "biceps_link",
         (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-1.571, 1.571)),
    Link("joint_3", "revolute", "biceps_link", "forearm_link",
         (0.04825, 0.0, 0.14203), (0.0, 1.5707963268, 0.0), (0.0, 1.0, 0.0), (-1.571, 1.571)),
    Link("joint_4", "revolute", "forearm_link", "wrist_1_link",
         (0.0, 0.0, 0.14203), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-1.745, 1.745)),
    Link("joint_5", "revolute", "wrist_1_link", "wrist_2_link",
         (0.0, 0.0, 0.0715), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (-2.617, 2.617)),
    Link("joint_6", "fixed", "wrist_2_link", "gripper_rail_link",
         (0.0, 0.0, 0.043), (0.0, 0.0, 0.0), None, None),
    Link("gripper_prismatic_joint_1", "prismatic", "gripper_rail_link", "gripper_1_link",
         (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.027)),
    Link("gripper_prismatic_joint_2", "prismatic", "gripper_rail_link", "gripper_2_link",
         (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.027)),
)
# fmt: on
"""The public URDF's chain (docs/reference.md#robot); the end effector is gripper_rail_link's
origin."""

EE_LINK = "gripper_rail_link"

RESET_POSE = (
    0.015339807878856412,
    -1.2931458041875956,
    1.0109710760673565,
    -1.3537670644267164,
    -0.07158577010132992,
    0.027,
)
"""Paper reset pose: joint_1..joint_5 then gripper opening (metres)."""

FK_ZERO_EE = (0.30478, 0.0, 0.26703)
FK_RESET_EE = (0.00559, 0.00009, 0.36414)
"""Forward-kinematics checkpoints every backend must reproduce to 1e-4 m."""

# --- task (docs/reference.md#task) ---------------------------------------------------------------

ACTION_BOUNDS = (0.05, 0.025, 0.025, 0.025, 0.05, 0.0005)
"""Largest change of each joint target per step; policies act in [-1, 1] scaled by these."""

TARGET_LOW = (-3.1, -1.571, -1.571, -1.745, -2.617, 0.003)
TARGET_HIGH = (3.1, 1.571, 1.571, 1.745, 2.617, 0.03)
"""Joint targets are clipped to these after each action."""

WORKSPACE_LOW = (-0.14, -0.13, 0.15)
WORKSPACE_HIGH = (0.14, 0.13, 0.41)
"""A move whose end effector would leave this box is rejected (joints stay)."""

FIXED_GOAL = (0.14, 0.0, 0.26)
GOAL_LOW = (-0.14, -0.13, 0.26)
GOAL_HIGH = (0.14, 0.13, 0.39)
"""Env1 goal and Env2's uniform goal region, drawn at every reset."""

EPISODE_STEPS = 100
EARLY_STOP_DISTANCE = 0.0005
SUCCESS_THRESHOLDS = (0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 0.0005)
"""Success radii (docs/reference.md#metrics) in metres (50, 20, 10, 5, 2, 1, 0.5 mm)."""

CONTROL_DT = 0.1
"""Control period of the real arm's loop (10 Hz); also the physics-mode control step."""

# --- servos (docs/reference.md#servos) -----------------------------------------------------------


@dataclass(frozen=True)
class ServoModel:
    """A Dynamixel model as protocol 1.0 sees it."""

    name: str
    model_number: int
    ticks: int  # ticks over ``span`` radians
    span: float  # radians covered by ``ticks``
    center: int  # tick that means 0 rad
    mass: float  # kg
    stall_torque: float  # N·m at 12 V
    no_load_speed: float  # rad/s at 12 V

    @property
    def rad_per_tick(self) -> float:
        return self.span / self.ticks


# Torques and speeds are the vendor's e-Manual figures at 12 V (AX-12A at 11.1 V); masses
# are those of docs/reference.md#robot.
SERVO_MODELS = {
    "AX-12A": ServoModel("AX-12A", 12, 1024, math.radians(300.0), 512, 0.055, 1.5, 5.97),
    "MX-28": ServoModel("MX-28", 29, 4096, 2 * math.pi, 2048, 0.072, 2.5, 5.76),
    "MX-64": ServoModel("MX-64", 310, 4096, 2 * math.pi, 2048, 0.126, 6.0, 6.60),
}


@dataclass(frozen=True)
class Servo:
    """One servo on the bus: the DoF it drives, its ID and model, direction and zero calibration."""

    dof: str
    id: int
    model: str
    inverted: bool = False
    offset: int = 0  # ticks added to the model's centre tick (0 rad), from calibration


SERVOS = (
    Servo("joint_1", 1, "MX-28"),
    Servo("joint_2", 2, "MX-64"),
    Servo("joint_3", 3, "MX-64", inverted=True),
    Servo("joint_4", 4, "MX-28", inverted=True),
    Servo("joint_5", 5, "AX-12A"),
    Servo("gripper", 6, "AX-12A"),
)

GRIPPER_OPENING = (0.002, 0.031)
"""Real gripper opening range (m) that the gripper servo's ticks map onto."""

TORQUE_LIMIT = 511
"""Protocol 1.0 torque limit (of 1023) used by the study: about 50 %."""

CONTROL_TABLE = {
    "model_number": (0, 2),
    "torque_enable": (24, 1),
    "goal_position": (30, 2),
    "moving_speed": (32, 2),
    "torque_limit": (34, 2),
    "present_position": (36, 2),
    "present_speed": (38, 2),
    "present_load": (40, 2),
    "present_voltage": (42, 1),
    "present_temperature": (43, 1),
    "moving": (46, 1),
}
"""Protocol 1.0 control-table (address, size in bytes), shared by the MX and AX series."""
