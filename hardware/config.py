"""Robot config for the robot PC: a TOML file whose defaults are ``hardware.widowx``.

``load_config(path)`` reads ``ROBOT.toml`` (see ``hardware/widowx_mk2.toml`` for every key),
fills what it leaves out from the WidowX constants and checks everything up front, so a typo
fails with the key's name and the fix before the serial port is opened, not mid-episode.
Every number must be finite and inside the range its field declares (NaN compares false with
everything, so a check written as ``m < 0`` would let it through).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hardware import widowx
from hardware.kinematics import end_effector
from hardware.ticks import TickMap
from hardware.validation import ConfigError, Rule, Together, between, one_of, option, rule_for
from hardware.validation import validate as check

__all__ = ["ConfigError", "RobotConfig", "load_config", "parse", "validate"]

DEFAULT_PATH = Path(__file__).with_name("widowx_mk2.toml")
BAUD_RATES = (
    9600,
    19200,
    38400,
    57600,
    115200,
    230400,
    460800,
    500000,
    576000,
    921600,
    1000000,
    1152000,
    2000000,
    2500000,
    3000000,
    3500000,
    4000000,
)
"""Baud rates dynamixel-sdk's PortHandler accepts."""

STEP_REFERENCES = ("command", "measured")
"""What an action is added to: the previous command (ours, the simulators') or the measured
joints (the study's physical env); docs/robot.md#step-reference measures both."""

RPM_PER_SPEED_UNIT = {"AX-12A": 0.111, "MX-28": 0.114, "MX-64": 0.114}
"""Protocol 1.0 moving-speed unit of each model (e-Manual), used to cap joint speed."""


METRES = between(-1.0, 1.0)
"""A box corner or goal (m): anything the end effector can reach lies within a metre of the base."""
RADIANS = between(-math.pi, math.pi)


def _vector(rule: Rule, size: int) -> Rule:
    return dataclasses.replace(rule, size=size)


def _gripper_tolerance(c) -> str | None:
    span = c.gripper_opening[1] - c.gripper_opening[0]
    if not 0 < c.gripper_reset_tolerance <= 0.1 * span:
        return (
            f"control.gripper_reset_tolerance = {c.gripper_reset_tolerance} m must lie in "
            f"(0, {0.1 * span:.4f}] (a tenth of the gripper's {span:.3f} m range)"
        )
    return None


def _retries_in_a_period(c) -> str | None:
    worst = (c.retries + 1) * c.packet_timeout
    if worst >= c.control_dt:
        return (
            f"bus.retries = {c.retries} with a {c.packet_timeout * 1e3:.0f} ms packet timeout "
            f"can take {worst * 1e3:.0f} ms, not within one control period "
            f"({c.control_dt * 1e3:.0f} ms): lower bus.retries or bus.latency_timer_ms"
        )
    return None


def _servos(c) -> str | None:
    dofs = [s.dof for s in c.servos]
    if sorted(dofs) != sorted(widowx.ACTUATED):
        return f"servos must drive each of {widowx.ACTUATED} once, got {dofs}"
    ids = [s.id for s in c.servos]
    if len(set(ids)) != len(ids) or not all(0 <= i <= 252 for i in ids):
        return f"servo ids must be distinct and in 0..252, got {ids}"
    for i, s in enumerate(c.servos):
        if s.dof == "gripper" and (s.inverted or s.offset):
            return (
                f"servos[{i}] (gripper): set its direction and zero with "
                "gripper.ticks, not inverted/offset"
            )
        if s.model not in widowx.SERVO_MODELS:
            return f"servos[{i}].model = {s.model!r}; known models: {sorted(widowx.SERVO_MODELS)}"
        units = speed_units(c.moving_speed, s.model)
        if not 1 <= units <= 1023:
            return (
                f"control.moving_speed = {c.moving_speed} rad/s is {units} speed "
                f"units on {s.model}; it must be 1..1023 (about 0.012..12 rad/s)"
            )
    return None


def _boxes(c) -> str | None:
    """Limits below their highs, the gripper's inside its opening, the reset pose inside the
    limits and the goals inside the workspace box."""
    lo, hi = np.asarray(c.target_low), np.asarray(c.target_high)
    if np.any(lo >= hi):
        return "safety.target_low must be below safety.target_high for every joint"
    if np.any(np.asarray(c.workspace_low) >= np.asarray(c.workspace_high)):
        return "safety.workspace_low must be below safety.workspace_high"
    if np.any(np.asarray(c.goal_low) > np.asarray(c.goal_high)):
        return "task.goal_low must not exceed task.goal_high"
    if c.gripper_opening[0] >= c.gripper_opening[1] or c.gripper_ticks[0] == c.gripper_ticks[1]:
        return "gripper.opening must be [closed, open] metres and gripper.ticks differ"
    if lo[-1] < c.gripper_opening[0] or hi[-1] > c.gripper_opening[1]:
        return (
            f"safety.target_low/high[5] (the gripper, {lo[-1]}..{hi[-1]} m) must lie inside "
            f"gripper.opening {list(c.gripper_opening)}"
        )
    pose = np.asarray(c.reset_pose)
    if np.any(pose < lo) or np.any(pose > hi):
        return "task.reset_pose lies outside safety.target_low/high"
    ws_low, ws_high = np.asarray(c.workspace_low), np.asarray(c.workspace_high)
    for name, point in (
        ("task.fixed_goal", c.fixed_goal),
        ("task.goal_low", c.goal_low),
        ("task.goal_high", c.goal_high),
    ):
        if np.any(np.asarray(point) < ws_low) or np.any(np.asarray(point) > ws_high):
            return f"{name} = {list(point)} lies outside the workspace box"
    return None


def _reset_pose_in_workspace(c) -> str | None:
    ee = end_effector(np.asarray(c.reset_pose))
    inside = np.all((ee >= c.workspace_low) & (ee <= c.workspace_high))
    if c.check_workspace and not inside:
        return (
            f"task.reset_pose puts the end effector at {ee.round(4)}, outside the "
            "workspace box: fix task.reset_pose or safety.workspace_low/high"
        )
    return None


def _ticks(c) -> str | None:
    """Joint limits must map inside each servo's tick range; a step must exceed one tick."""
    tm = TickMap(c)
    for i, s in enumerate(c.servos):
        ticks = widowx.SERVO_MODELS[s.model].ticks
        j = tm.order[i]
        lo, hi = tm.tick_low[j], tm.tick_high[j]
        if lo < 0 or hi > ticks - 1:
            return (
                f"limits of {s.dof} map to ticks {lo}..{hi}, outside 0..{ticks - 1} "
                f"of the {s.model}: fix servos[{i}].offset or safety.target_low/high"
            )
        if c.action_bounds[j] < tm.resolution[j]:
            return f"safety.action_bounds[{j}] is below one tick of {s.dof}"
    return None


@dataclass(frozen=True)
class RobotConfig:
    """Everything the robot PC needs besides the policy file. Vectors are in ACTUATED order.

    Each field declares what it accepts (``hardware.validation``); units as in widowx_mk2.toml.
    """

    port: str = option("/dev/ttyUSB0", Rule(nonempty=True))  # a device path or URL
    baud: int = option(1000000, one_of(*BAUD_RATES))
    # USB adapter latency; sets the SDK's packet timeout
    latency_timer_ms: float = option(16.0, between(0, 1000, low_open=True))
    # extra tries of a failed packet before it counts as a comm fault
    retries: int = option(1, between(0, 10))
    # largest share of packet tries that may fail (lost, late, corrupt replies) over the last
    # control.rate_window steps, even when every retry got through
    loss_tolerance: float = option(0.05, between(0, 1))
    # s to turn torque off and read it back (reopening the port)
    shutdown_timeout: float = option(3.0, between(0, 60, low_open=True))
    rate_hz: float = option(1.0 / widowx.CONTROL_DT, between(0, 1000, low_open=True))
    # °C, read every step with the positions; at or above it: stop
    max_temperature: int = option(70, between(1, 99))
    torque_limit: int = option(widowx.TORQUE_LIMIT, between(1, 1023))
    moving_speed: float = option(1.0, between(0, 12.5, low_open=True))  # rad/s cap, every joint
    reset_timeout: float = option(10.0, between(0, 600, low_open=True))  # s to reach the pose
    # rad: an arm joint this close counts as at the reset pose
    reset_tolerance: float = option(0.05, between(0, 0.2, low_open=True))
    # m of gripper opening, likewise
    gripper_reset_tolerance: float = option(0.001, between(0, 0.1, low_open=True))
    # what an action is added to: "command" | "measured"
    step_reference: str = option("command", one_of(*STEP_REFERENCES))
    # largest relative error of the mean control period ...
    rate_tolerance: float = option(0.1, between(0, 5, low_open=True))
    rate_window: int = option(20, between(2, 10_000))  # ... over this many periods in a row
    # share of the control period a forward pass may take
    policy_budget: float = option(0.25, between(0, 0.9, low_open=True))
    clip_actions: bool = option(True)
    clip_joints: bool = option(True)
    check_workspace: bool = option(True)
    position_margin: tuple[float, ...] = option(
        (0.05, 0.05, 0.05, 0.05, 0.05, 0.002), _vector(between(0, 0.5), 6)
    )
    tracking_error: tuple[float, ...] = option(
        (0.2, 0.2, 0.2, 0.2, 0.2, 0.005), _vector(between(0, 1, low_open=True), 6)
    )
    tracking_steps: int = option(5, between(1, 1000))
    action_bounds: tuple[float, ...] = option(
        widowx.ACTION_BOUNDS, _vector(between(0, 0.5, low_open=True), 6)
    )
    target_low: tuple[float, ...] = option(widowx.TARGET_LOW, _vector(RADIANS, 6))
    target_high: tuple[float, ...] = option(widowx.TARGET_HIGH, _vector(RADIANS, 6))
    workspace_low: tuple[float, ...] = option(widowx.WORKSPACE_LOW, _vector(METRES, 3))
    workspace_high: tuple[float, ...] = option(widowx.WORKSPACE_HIGH, _vector(METRES, 3))
    reset_pose: tuple[float, ...] = option(widowx.RESET_POSE, _vector(RADIANS, 6))
    fixed_goal: tuple[float, ...] = option(widowx.FIXED_GOAL, _vector(METRES, 3))
    goal_low: tuple[float, ...] = option(widowx.GOAL_LOW, _vector(METRES, 3))
    goal_high: tuple[float, ...] = option(widowx.GOAL_HIGH, _vector(METRES, 3))
    gripper_opening: tuple[float, ...] = option(widowx.GRIPPER_OPENING, _vector(between(0, 0.1), 2))
    # ticks at closed and fully open: calibrate
    gripper_ticks: tuple[int, ...] = option((512, 812), _vector(between(0, 4095), 2))
    servos: tuple[widowx.Servo, ...] = option(widowx.SERVOS)  # checked with the others below

    TOGETHER = (
        Together(("gripper_reset_tolerance", "gripper_opening"), _gripper_tolerance),
        Together(("retries", "latency_timer_ms", "rate_hz"), _retries_in_a_period),
        Together(("servos", "moving_speed"), _servos),
        Together(("target_low", "target_high", "workspace_low", "reset_pose"), _boxes),
        Together(("reset_pose", "workspace_low", "workspace_high"), _reset_pose_in_workspace),
        Together(("servos", "target_low", "target_high", "action_bounds"), _ticks),
    )

    @property
    def control_dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def packet_timeout(self) -> float:
        """Seconds the SDK waits for one status packet (its formula, with our latency)."""
        return (2.0 * self.latency_timer_ms + 2.0) / 1000.0

    @property
    def transaction_timeout(self) -> float:
        """Wall-clock bound on one packet and its reply, whatever the line does (a line that
        keeps sending bytes never times out in the SDK's own receive loop)."""
        return 2.0 * self.packet_timeout

    @property
    def step_timeout(self) -> float:
        """Wall-clock bound on one control step before the watchdog thread broadcasts torque
        off on its own: three periods, or what the step's six reads and one write may take
        with every try at its transaction bound, whichever is longer."""
        return max(3.0 * self.control_dt, 7.0 * (self.retries + 1) * self.transaction_timeout)

    def with_overrides(self, **changes) -> RobotConfig:
        """A copy with some fields changed, checked like a loaded file."""
        return validate(replace(self, **changes))


# (section, key) -> field name; the layout of widowx_mk2.toml.
_KEYS = {
    ("bus", "port"): "port",
    ("bus", "baud"): "baud",
    ("bus", "latency_timer_ms"): "latency_timer_ms",
    ("bus", "retries"): "retries",
    ("bus", "loss_tolerance"): "loss_tolerance",
    ("bus", "shutdown_timeout"): "shutdown_timeout",
    ("control", "rate_hz"): "rate_hz",
    ("control", "max_temperature"): "max_temperature",
    ("control", "torque_limit"): "torque_limit",
    ("control", "moving_speed"): "moving_speed",
    ("control", "reset_timeout"): "reset_timeout",
    ("control", "reset_tolerance"): "reset_tolerance",
    ("control", "gripper_reset_tolerance"): "gripper_reset_tolerance",
    ("control", "step_reference"): "step_reference",
    ("control", "rate_tolerance"): "rate_tolerance",
    ("control", "rate_window"): "rate_window",
    ("control", "policy_budget"): "policy_budget",
    ("safety", "clip_actions"): "clip_actions",
    ("safety", "clip_joints"): "clip_joints",
    ("safety", "check_workspace"): "check_workspace",
    ("safety", "position_margin"): "position_margin",
    ("safety", "tracking_error"): "tracking_error",
    ("safety", "tracking_steps"): "tracking_steps",
    ("safety", "action_bounds"): "action_bounds",
    ("safety", "target_low"): "target_low",
    ("safety", "target_high"): "target_high",
    ("safety", "workspace_low"): "workspace_low",
    ("safety", "workspace_high"): "workspace_high",
    ("task", "reset_pose"): "reset_pose",
    ("task", "fixed_goal"): "fixed_goal",
    ("task", "goal_low"): "goal_low",
    ("task", "goal_high"): "goal_high",
    ("gripper", "opening"): "gripper_opening",
    ("gripper", "ticks"): "gripper_ticks",
}
_SERVO_KEYS = ("dof", "id", "model", "inverted", "offset")
_NAMES = {attr: f"{section}.{key}" for (section, key), attr in _KEYS.items()}


def _typed(name: str, value, kind):
    """``value`` as ``kind`` or a ConfigError saying what the key must hold."""
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, not {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name} must be a whole number, not {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{name} must be a number, not {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{name} must be a finite number, not {value!r}")
        return float(value)
    if not isinstance(value, str):
        raise ConfigError(f'{name} must be a string in quotes (e.g. "/dev/ttyUSB0"), not {value!r}')
    return value


def _list(name: str, value, size: int, kind) -> tuple:
    if not isinstance(value, list) or len(value) != size:
        raise ConfigError(f"{name} must be a list of {size} numbers, not {value!r}")
    return tuple(_typed(f"{name}[{i}]", v, kind) for i, v in enumerate(value))


def _servo(i: int, table) -> widowx.Servo:
    where = f"servos[{i}]"
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a [[servos]] table")
    unknown = set(table) - set(_SERVO_KEYS)
    if unknown:
        raise ConfigError(f"unknown key(s) {sorted(unknown)} in {where}; known: {_SERVO_KEYS}")
    for key in ("dof", "id", "model"):
        if key not in table:
            raise ConfigError(f"{where} lacks '{key}' (each [[servos]] needs dof, id, model)")
    return widowx.Servo(
        dof=_typed(f"{where}.dof", table["dof"], str),
        id=_typed(f"{where}.id", table["id"], int),
        model=_typed(f"{where}.model", table["model"], str),
        inverted=_typed(f"{where}.inverted", table.get("inverted", False), bool),
        offset=_typed(f"{where}.offset", table.get("offset", 0), int),
    )


def parse(data: dict, source: str = "config") -> RobotConfig:
    """A checked RobotConfig from a parsed TOML document; missing keys keep their defaults."""
    defaults = RobotConfig()
    values = {}
    for section, body in data.items():
        if section == "servos":
            if not isinstance(body, list):
                raise ConfigError(f"{source}: 'servos' must be an array of [[servos]] tables")
            values["servos"] = tuple(_servo(i, t) for i, t in enumerate(body))
            continue
        known = sorted({k for s, k in _KEYS if s == section})
        if not known:
            sections = sorted({s for s, _ in _KEYS} | {"servos"})
            raise ConfigError(f"{source}: unknown section [{section}]; sections are {sections}")
        if not isinstance(body, dict):
            raise ConfigError(f"{source}: '{section}' must be a [{section}] table")
        for key, value in body.items():
            name = f"{section}.{key}"
            if (section, key) not in _KEYS:
                raise ConfigError(f"{source}: unknown key '{name}'; [{section}] knows {known}")
            attr = _KEYS[(section, key)]
            default = getattr(defaults, attr)
            size = rule_for(RobotConfig, attr).size
            if size:
                kind = int if attr == "gripper_ticks" else float
                values[attr] = _list(name, value, size, kind)
            else:
                values[attr] = _typed(name, value, type(default))
    try:
        return validate(replace(defaults, **values))
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_config(path=None) -> RobotConfig:
    """Read and check a robot TOML file; ``None`` gives the shipped WidowX MKII defaults."""
    if path is None:
        return RobotConfig()
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"no robot config at {path}; copy {DEFAULT_PATH} and edit it")
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read the robot config {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path} is not UTF-8 text (byte {exc.start}): save it as UTF-8"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path} is not valid TOML: {exc}") from None
    return parse(data, str(path))


def validate(c: RobotConfig) -> RobotConfig:
    """Every field's type and declared rule, then the class's rules between fields
    (``RobotConfig.TOGETHER``); returns ``c`` or raises ConfigError."""
    return check(c, names=_NAMES)


def speed_units(rad_per_s: float, model: str) -> int:
    """Protocol 1.0 moving-speed value for a joint-speed cap (0 would mean 'no cap': never)."""
    rpm = rad_per_s * 60.0 / (2.0 * math.pi)
    return int(round(rpm / RPM_PER_SPEED_UNIT[model]))
