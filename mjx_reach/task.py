"""The reaching task's rules (docs/reference.md#task), written once for NumPy and JAX alike.

Every function takes the array module ``xp`` (``numpy`` or ``jax.numpy``), so the MJX env, the
Gymnasium backends and the robot PC apply exactly the same arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from numbers import Real

import numpy as np

from hardware import rules, widowx
from hardware.config import RobotConfig
from hardware.metrics import threshold_key
from hardware.observation import DICT_LAYOUTS, LAYOUTS, assemble
from hardware.validation import (
    Rule,
    Together,
    at_least,
    between,
    one_of,
    option,
    positive,
    validate,
)
from mjx_reach.errors import ConfigError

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
GOAL_ONLY_REWARDS = (
    "dense",
    "distance",
    "sparse",
    "distance_sparse",
    "distance_bonus",
    "distance_cone",
)
"""The rewards that depend on the goals alone: HER recomputes them after relabelling."""
REWARDS = GOAL_ONLY_REWARDS + ("action_penalty", "progress")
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
POINT = Rule(size=3)
"""A point or direction: 3 finite numbers (x, y, z in m)."""
RELATIVE = between(0, 1, high_open=True)
"""A relative randomisation range: each value scaled by U(1 - r, 1 + r)."""


def _physics_in_kinematic_mode(c) -> tuple[str, str] | None:
    on = [n for n in PHYSICS_RANDOMIZATION if getattr(c, n)]
    if c.dynamics == "kinematic" and on:
        return f"{', '.join(on)} randomise the physics: use dynamics='position'", on[0]
    return None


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

    goal: str = option("fixed", one_of(*GOALS))
    obs: str = option("paper", one_of(*OBS_LAYOUTS))
    reward: str = option("dense", one_of(*REWARDS))
    dynamics: str = option("kinematic", one_of(*DYNAMICS))
    # end an episode below 0.5 mm (the study's text; its code: never)
    termination: bool = option(True)
    episode_length: int = option(widowx.EPISODE_STEPS, at_least(1))
    sparse_threshold: float = option(0.02, positive())
    action_penalty: float = option(0.01, at_least(0))
    # < 1 restricts the per-step joint move (study's future work)
    action_scale: float = option(1.0, between(0, 1, low_open=True))
    ctrl_dt: float = option(widowx.CONTROL_DT, positive())
    sim_dt: float = option(0.002, positive())
    fixed_goal: tuple[float, float, float] = option(widowx.FIXED_GOAL, POINT)
    # Domain randomisation (JAX env only), drawn per env and per episode from the reset key.
    # Physics mode: relative ranges (0.2 = each value scaled by U(0.8, 1.2)) and a friction cap.
    rand_kp: float = option(0.0, RELATIVE)  # actuator position gain
    rand_kv: float = option(0.0, RELATIVE)  # actuator damping
    rand_friction: float = option(0.0, at_least(0))  # joint friction loss U(0, value) N·m
    rand_armature: float = option(0.0, RELATIVE)  # joint armature
    rand_mass: float = option(0.0, RELATIVE)  # link masses (and inertias)
    # Both modes: what the servos and their bus do to observations and commands.
    # observed joints rounded to servo ticks (docs/reference.md#servos)
    quantize: bool = option(False)
    latency: int = option(0, at_least(0))  # actions take effect U{0..latency} control steps late
    # std (rad, m for the gripper) of Gaussian noise on observed joints
    obs_noise: float = option(0.0, at_least(0))
    # calibration error: observed = true + U(-value, value) rad
    joint_offset: float = option(0.0, at_least(0))
    # dead band U(0, value) rad between commanded and achieved joints
    backlash: float = option(0.0, at_least(0))
    # Task variants (the study's future work).
    orientation: bool = option(False)  # gripper approach axis in obs and reward
    target_axis: tuple[float, float, float] = option((1.0, 0.0, 0.0), POINT)
    # reward term -weight * (1 - axis · target_axis)
    orientation_weight: float = option(0.05, at_least(0))
    # > 0: the goal drifts at up to this speed (m/s), bouncing in the region
    goal_speed: float = option(0.0, at_least(0))
    obstacle: bool = option(False)  # a sphere the arm must not touch
    obstacle_pos: tuple[float, float, float] = option((0.08, 0.0, 0.33), POINT)
    obstacle_radius: float = option(0.025, positive())
    # subtracted from the reward on every step in contact
    collision_penalty: float = option(1.0, at_least(0))
    # per metre the end effector of a refused move would have left the workspace box: a refused
    # move leaves the state as it was whatever the action, so without it the critic's value is
    # flat in the action there and gives a deterministic actor no way back inside
    workspace_penalty: float = option(0.0, at_least(0))

    TOGETHER = (
        Together(
            ("ctrl_dt", "sim_dt"),
            lambda c: (
                f"ctrl_dt={c.ctrl_dt} must be at least sim_dt={c.sim_dt} in position mode"
                if c.dynamics == "position" and c.ctrl_dt < c.sim_dt
                else None
            ),
        ),
        Together(PHYSICS_RANDOMIZATION, _physics_in_kinematic_mode),
        Together(
            ("orientation", "obs"),
            lambda c: (
                "orientation needs obs='paper', 'goal' or 'goal_base': HER relabels positions only"
                if c.orientation and c.obs in DICT_LAYOUTS
                else None
            ),
        ),
        Together(
            ("target_axis", "orientation"),
            lambda c: (
                "target_axis must be a non-zero vector"
                if c.orientation and not np.linalg.norm(c.target_axis) > 0
                else None
            ),
        ),
    )

    def __post_init__(self):
        for f in fields(self):  # vectors from YAML/JSON lists or arrays, as tuples of floats
            value = getattr(self, f.name)
            if isinstance(f.default, tuple) and isinstance(value, list | tuple | np.ndarray):
                entries = (
                    float(v) if isinstance(v, Real) and not isinstance(v, bool) else v
                    for v in value
                )
                object.__setattr__(self, f.name, tuple(entries))
        validate(self, what="env options")

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @property
    def substeps(self) -> int:
        return max(1, round(self.ctrl_dt / self.sim_dt))

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def penalized(self) -> bool:
        """Whether the reward has terms beyond the goal reward (``State.metrics['penalty']``,
        which HER keeps beside its relabelled goal reward)."""
        return self.orientation or self.obstacle or self.workspace_penalty > 0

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
    if kind == "distance_cone":  # a bonus of 1 at the goal falling to 0 at the threshold
        return xp.maximum(1 - d / sparse_threshold, 0) - d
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
