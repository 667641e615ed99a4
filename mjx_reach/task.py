"""The reaching task's rules (docs/reference.md#task), written once for NumPy and JAX alike.

Every function takes the array module ``xp`` (``numpy`` or ``jax.numpy``), so the MJX env, the
Gymnasium backends and the robot PC apply exactly the same arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from numbers import Integral, Real

import numpy as np

from hardware import rules, widowx
from hardware.config import RobotConfig
from hardware.metrics import threshold_key
from hardware.observation import LAYOUTS, assemble
from mjx_reach.errors import ConfigError, did_you_mean

ACTION_BOUNDS = np.asarray(widowx.ACTION_BOUNDS, dtype=np.float32)
TARGET_LOW = np.asarray(widowx.TARGET_LOW, dtype=np.float32)
TARGET_HIGH = np.asarray(widowx.TARGET_HIGH, dtype=np.float32)
WORKSPACE_LOW = np.asarray(widowx.WORKSPACE_LOW, dtype=np.float32)
WORKSPACE_HIGH = np.asarray(widowx.WORKSPACE_HIGH, dtype=np.float32)
GOAL_LOW = np.asarray(widowx.GOAL_LOW, dtype=np.float32)
GOAL_HIGH = np.asarray(widowx.GOAL_HIGH, dtype=np.float32)
FIXED_GOAL = np.asarray(widowx.FIXED_GOAL, dtype=np.float32)
RESET_POSE = np.asarray(widowx.RESET_POSE, dtype=np.float32)
THRESHOLDS = widowx.SUCCESS_THRESHOLDS

OBS_LAYOUTS = tuple(LAYOUTS)
"""The observation layouts (their one definition: ``hardware.observation.LAYOUTS``)."""
REWARDS = (
    "dense",
    "distance",
    "sparse",
    "distance_sparse",
    "distance_bonus",
    "action_penalty",
    "progress",
)
GOAL_ONLY_REWARDS = ("dense", "distance", "sparse", "distance_sparse", "distance_bonus")
STUDY_REWARD = "dense"
"""The study's reward (−d²): evaluations score every policy with it, whatever it trained on."""
DYNAMICS = ("kinematic", "position")
GOALS = ("fixed", "random")

PHYSICS_RANDOMIZATION = ("rand_kp", "rand_kv", "rand_friction", "rand_armature", "rand_mass")
SENSOR_RANDOMIZATION = ("quantize", "latency", "obs_noise", "joint_offset", "backlash")
RANDOMIZATION = PHYSICS_RANDOMIZATION + SENSOR_RANDOMIZATION
"""Domain-randomisation options of ``ReachConfig``; every one is off by default."""
TASK_VARIANTS = ("orientation", "goal_speed", "obstacle")
"""Task-variant options the JAX env implements (the Gymnasium backends refuse them)."""


CHOICES = {"goal": GOALS, "obs": OBS_LAYOUTS, "reward": REWARDS, "dynamics": DYNAMICS}
FLAG_OPTIONS = ("termination", "quantize", "orientation", "obstacle")
VECTOR_OPTIONS = ("fixed_goal", "target_axis", "obstacle_pos")
RANGES: dict[str, tuple[tuple[float, bool] | None, tuple[float, bool] | None, bool]] = {
    # name: ((low, inclusive) or None, (high, inclusive) or None, whole number)
    "episode_length": ((1, True), None, True),
    "latency": ((0, True), None, True),
    "sparse_threshold": ((0, False), None, False),
    "action_penalty": ((0, True), None, False),
    "action_scale": ((0, False), (1, True), False),
    "ctrl_dt": ((0, False), None, False),
    "sim_dt": ((0, False), None, False),
    "rand_kp": ((0, True), (1, False), False),
    "rand_kv": ((0, True), (1, False), False),
    "rand_friction": ((0, True), None, False),
    "rand_armature": ((0, True), (1, False), False),
    "rand_mass": ((0, True), (1, False), False),
    "obs_noise": ((0, True), None, False),
    "joint_offset": ((0, True), None, False),
    "backlash": ((0, True), None, False),
    "orientation_weight": ((0, True), None, False),
    "goal_speed": ((0, True), None, False),
    "obstacle_radius": ((0, False), None, False),
    "collision_penalty": ((0, True), None, False),
}
"""What each numeric option of ``ReachConfig`` accepts; every value must also be finite."""


def _is_real(value) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool)


def _within(value, low, high) -> bool:
    if low is not None and not (value >= low[0] if low[1] else value > low[0]):
        return False
    return high is None or (value <= high[0] if high[1] else value < high[0])


def _range_text(low, high) -> str:
    parts = [f"{'>=' if low[1] else '>'} {low[0]:g}"] if low else []
    parts += [f"{'<=' if high[1] else '<'} {high[0]:g}"] if high else []
    return " and ".join(parts) if parts else "finite"


def _bad(name: str, value, allowed: str, choices=()) -> ConfigError:
    """The error for env option ``name``: its value and what it accepts (one line)."""
    shown = list(value) if isinstance(value, tuple) else value
    hint = did_you_mean(value, choices) if choices and isinstance(value, str) else ""
    message = f"env option {name}={shown!r} is not allowed: {name} must be {allowed}{hint}"
    return ConfigError(message, key=name)


def _tick_grid() -> tuple[np.ndarray, np.ndarray]:
    """(base, resolution) of the six DoFs' servo ticks: ``hardware.rules.tick_grid`` for the
    robot config's default calibration, as on the robot PC (float32, as the env computes)."""
    c = RobotConfig()
    base, size = rules.tick_grid(c.servos, c.gripper_opening, c.gripper_ticks)
    return base.astype(np.float32), size.astype(np.float32)


TICK_BASE, TICK_SIZE = _tick_grid()


@dataclass(frozen=True)
class ReachConfig:
    """Settings of one reaching env. Every field is a keyword of ``mjx_reach.make``."""

    goal: str = "fixed"
    obs: str = "paper"
    reward: str = "dense"
    dynamics: str = "kinematic"
    termination: bool = True  # end an episode below 0.5 mm (the study's text; its code: never)
    episode_length: int = widowx.EPISODE_STEPS
    sparse_threshold: float = 0.02
    action_penalty: float = 0.01
    action_scale: float = 1.0  # < 1 restricts the per-step joint move (study's future work)
    ctrl_dt: float = widowx.CONTROL_DT
    sim_dt: float = 0.002
    fixed_goal: tuple[float, float, float] = field(default=widowx.FIXED_GOAL)
    # Domain randomisation (JAX env only), drawn per env and per episode from the reset key.
    # Physics mode: relative ranges (0.2 = each value scaled by U(0.8, 1.2)) and a friction cap.
    rand_kp: float = 0.0  # actuator position gain
    rand_kv: float = 0.0  # actuator damping
    rand_friction: float = 0.0  # joint friction loss U(0, value) N·m
    rand_armature: float = 0.0  # joint armature
    rand_mass: float = 0.0  # link masses (and inertias)
    # Both modes: what the servos and their bus do to observations and commands.
    quantize: bool = False  # observed joints rounded to servo ticks (docs/reference.md#servos)
    latency: int = 0  # actions take effect U{0..latency} control steps late
    obs_noise: float = 0.0  # std (rad, m for the gripper) of Gaussian noise on observed joints
    joint_offset: float = 0.0  # calibration error: observed = true + U(-value, value) rad
    backlash: float = 0.0  # dead band U(0, value) rad between commanded and achieved joints
    # Task variants (the study's future work).
    orientation: bool = False  # gripper approach axis in obs and reward
    target_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    orientation_weight: float = 0.05  # reward term -weight * (1 - axis · target_axis)
    goal_speed: float = (
        0.0  # > 0: the goal drifts at up to this speed (m/s), bouncing in the region
    )
    obstacle: bool = False  # a sphere the arm must not touch
    obstacle_pos: tuple[float, float, float] = (0.08, 0.0, 0.33)
    obstacle_radius: float = 0.025
    collision_penalty: float = 1.0  # subtracted from the reward on every step in contact

    def __post_init__(self):
        for name in VECTOR_OPTIONS:  # lists from YAML/JSON
            value = getattr(self, name)
            ok = isinstance(value, list | tuple | np.ndarray) and len(value) == 3
            if not ok or not all(_is_real(v) and np.isfinite(v) for v in value):
                raise _bad(name, value, "a list of 3 finite numbers (x, y, z in m)")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        for name, allowed in CHOICES.items():
            value = getattr(self, name)
            if not isinstance(value, str) or value not in allowed:
                raise _bad(name, value, f"one of {', '.join(allowed)}", allowed)
        for name in FLAG_OPTIONS:
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise _bad(name, getattr(self, name), "True or False")
        for name, (low, high, integer) in RANGES.items():
            value = getattr(self, name)
            if integer and not (isinstance(value, Integral) and not isinstance(value, bool)):
                raise _bad(name, value, "a whole number " + _range_text(low, high))
            if not (_is_real(value) and np.isfinite(value) and _within(value, low, high)):
                raise _bad(name, value, _range_text(low, high))
        if self.dynamics == "position" and self.ctrl_dt < self.sim_dt:
            raise ConfigError(
                f"ctrl_dt={self.ctrl_dt} must be at least sim_dt={self.sim_dt} in position mode",
                key="ctrl_dt",
            )
        if self.dynamics == "kinematic" and any(getattr(self, n) for n in PHYSICS_RANDOMIZATION):
            on = [n for n in PHYSICS_RANDOMIZATION if getattr(self, n)]
            raise ConfigError(
                f"{', '.join(on)} randomise the physics: use dynamics='position'", key=on[0]
            )
        if self.orientation and self.obs == "dict":
            raise ConfigError(
                "orientation needs obs='paper' or 'goal': HER relabels positions only",
                key="orientation",
            )
        if self.orientation and not np.linalg.norm(self.target_axis) > 0:
            raise ConfigError("target_axis must be a non-zero vector", key="target_axis")

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @property
    def substeps(self) -> int:
        return max(1, round(self.ctrl_dt / self.sim_dt))

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def randomized(self) -> bool:
        """Whether any domain randomisation is on."""
        return any(getattr(self, name) for name in RANDOMIZATION)

    def nominal(self) -> ReachConfig:
        """This config with every domain randomisation off."""
        defaults = ReachConfig()
        return replace(self, **{name: getattr(defaults, name) for name in RANDOMIZATION})


LIMITS = rules.Limits(ACTION_BOUNDS, TARGET_LOW, TARGET_HIGH, WORKSPACE_LOW, WORKSPACE_HIGH)
"""The robot's default limits (``hardware.widowx``), in the env's float32."""


def apply_action(targets, action, end_effector, xp, action_scale: float = 1.0) -> rules.Move:
    """The action rule (``hardware.rules.apply_action``) with the task's limits: the next joint
    targets after a policy action in [-1, 1], refused where ``end_effector`` leaves the box."""
    return rules.apply_action(targets, action, LIMITS, end_effector, action_scale, xp)


def distance(achieved, desired, xp):
    return xp.sqrt(xp.sum((achieved - desired) ** 2, axis=-1))


def goal_reward(kind: str, achieved, desired, xp, sparse_threshold: float):
    """Reward that depends on the goals alone: what HER recomputes after relabelling."""
    if kind not in GOAL_ONLY_REWARDS:
        raise ConfigError(
            f"reward {kind!r} depends on more than the goals; HER relabelling needs one of "
            f"{GOAL_ONLY_REWARDS}"
        )
    d = distance(achieved, desired, xp)
    if kind == "dense":
        return -(d**2)
    if kind == "distance":
        return -d
    if kind == "distance_bonus":  # −d's slope plus 1 per step inside the threshold, no step cost
        return (d <= sparse_threshold).astype(d.dtype) - d
    missed = -(d > sparse_threshold).astype(d.dtype)
    if kind == "distance_sparse":  # −d's slope plus a step cost until inside the threshold
        return missed - d
    return missed


def reward(config: ReachConfig, achieved, desired, action, prev_distance, xp):
    """Step reward of the configured kind (dense −d² by default; docs/reference.md#task)."""
    if config.reward in GOAL_ONLY_REWARDS:
        return goal_reward(config.reward, achieved, desired, xp, config.sparse_threshold)
    d = distance(achieved, desired, xp)
    if config.reward == "action_penalty":
        return -(d**2) - config.action_penalty * xp.sum(xp.clip(action, -1, 1) ** 2, axis=-1)
    return prev_distance - d  # progress


def success_metrics(d, xp) -> dict:
    """Success flags (1.0/0.0) at every success radius (docs/reference.md#metrics) of ``d``."""
    return {f"success_{threshold_key(t)}": (d <= t).astype(xp.float32) for t in THRESHOLDS}


def quantize(joints, xp):
    """Joint values rounded to the servos' ticks, as the robot PC reads them."""
    return rules.quantize(joints, TICK_BASE, TICK_SIZE, xp)


def observation(layout: str, ee, joints, goal, xp):
    """Observation of a layout: the one definition in ``hardware.observation``."""
    return assemble(layout, ee, joints, goal, xp)
