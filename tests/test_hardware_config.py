"""Robot config: the shipped TOML equals the WidowX constants; malformed files name the key."""

import math

import pytest

from hardware import widowx
from hardware.config import (
    _KEYS,
    DEFAULT_PATH,
    ConfigError,
    RobotConfig,
    load_config,
    parse,
)
from hardware.validation import ANY, rule_for


def test_shipped_file_is_the_defaults():
    config = load_config(DEFAULT_PATH)
    assert config == RobotConfig() == load_config(None)
    assert config.action_bounds == widowx.ACTION_BOUNDS
    assert config.reset_pose == widowx.RESET_POSE
    assert config.torque_limit == widowx.TORQUE_LIMIT == 511
    assert config.control_dt == pytest.approx(widowx.CONTROL_DT)
    assert [(s.dof, s.id, s.model, s.inverted) for s in config.servos] == [
        (s.dof, s.id, s.model, s.inverted) for s in widowx.SERVOS
    ]


def test_partial_file_keeps_defaults(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text('[bus]\nport = "/dev/ttyACM0"\n[control]\nrate_hz = 12\n')
    config = load_config(path)
    assert config.port == "/dev/ttyACM0" and config.rate_hz == 12.0
    assert config.servos == RobotConfig().servos


@pytest.mark.parametrize(
    "doc, words",
    [
        ({"bus": {"prot": "/dev/x"}}, ["bus.prot", "port"]),
        ({"buss": {}}, ["[buss]", "bus"]),
        ({"bus": {"baud": "fast"}}, ["bus.baud", "whole number"]),
        ({"bus": {"baud": 12345}}, ["bus.baud", "12345"]),
        ({"safety": {"action_bounds": [0.1, 0.1]}}, ["safety.action_bounds", "6 numbers"]),
        ({"safety": {"clip_joints": "yes"}}, ["safety.clip_joints", "true or false"]),
        ({"bus": {"retries": 5}}, ["bus.retries", "control period"]),
        ({"control": {"torque_limit": 2000}}, ["torque_limit=2000", ">= 1 and <= 1023"]),
        ({"task": {"reset_pose": [0, 0, 0, 0, 0, 0.01]}}, ["task.reset_pose", "workspace"]),
        ({"safety": {"target_low": [0.1] * 6}}, ["target_low", "below"]),
    ],
)
def test_malformed_values_name_the_key(doc, words):
    with pytest.raises(ConfigError) as info:
        parse(doc, "robot.toml")
    for word in words:
        assert word in str(info.value)


def _servos(**change):
    rows = [{"dof": s.dof, "id": s.id, "model": s.model} for s in widowx.SERVOS]
    rows[2].update(change)
    return {"servos": rows}


@pytest.mark.parametrize(
    "change, words",
    [
        ({"model": "XM-430"}, ["servos[2].model", "MX-64"]),
        ({"id": 1}, ["distinct"]),
        ({"dof": "joint_9"}, ["joint_3"]),
        ({"colour": "red"}, ["servos[2]", "colour"]),
        ({"offset": 3000}, ["joint_3", "servos[2].offset"]),
    ],
)
def test_malformed_servo_tables(change, words):
    with pytest.raises(ConfigError) as info:
        parse(_servos(**change))
    for word in words:
        assert word in str(info.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(ConfigError, match="no robot config"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[bus\nport = 1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


@pytest.mark.parametrize(
    "section, key, value, words",
    [
        ("control", "gripper_reset_tolerance", 0.05, "(0, 0.0029]"),  # the old joint value
        ("control", "reset_tolerance", 0.5, "> 0 and <= 0.2"),
        ("control", "step_reference", "joints", "one of command, measured"),
        ("safety", "tracking_steps", 0, ">= 1 and <= 1000"),
        ("safety", "tracking_error", [0.2] * 5 + [0.0], "> 0 and <= 1 (entry 5 is 0.0)"),
        ("safety", "position_margin", [0.1] * 5, "list of 6 numbers"),
    ],
)
def test_limits_of_the_checks_are_validated(section, key, value, words):
    with pytest.raises(ConfigError) as info:
        parse({section: {key: value}})
    assert words in str(info.value) and key in str(info.value)


def test_shipped_toml_holds_every_default():
    """widowx_mk2.toml lists every key at its default: loading it equals RobotConfig()."""
    assert load_config(DEFAULT_PATH) == RobotConfig()


NEGATIVE_IS_VALID = {"target_low", "target_high", "reset_pose", "workspace_low", "goal_low"}
"""Keys where a negative number can be right (joint angles, box corners left of the base)."""
HUGE = 1e12


def _bad_values(attr: str, default) -> list:
    """Values no key may hold: NaN, infinities, huge, the wrong type, negative where a
    negative makes no sense. For a vector the bad value replaces its first entry."""
    if isinstance(default, bool):
        return [math.nan, "yes", 1]
    if isinstance(default, str):
        return [math.nan, 1, ""]
    if isinstance(default, tuple):
        first = default[0]
        bad = [math.nan, math.inf, -math.inf, HUGE, -HUGE, "1", True]
        if isinstance(first, int):
            bad += [10**12, 1.5]
        if attr not in NEGATIVE_IS_VALID:
            bad.append(-1)
        vectors = [[v, *default[1:]] for v in bad]
        return vectors + ["x", list(default[:-1])]  # not a list, one entry short
    bad = [math.nan, math.inf, -math.inf, "1", True, [1.0], -1, HUGE]
    if isinstance(default, int):
        bad += [10**12, 1.5]
    return bad


CASES = [
    pytest.param(section, key, value, id=f"{section}.{key}={value!r}")
    for (section, key), attr in _KEYS.items()
    for value in _bad_values(attr, getattr(RobotConfig(), attr))
]


@pytest.mark.parametrize("section, key, value", CASES)
def test_every_key_refuses_nan_inf_huge_negative_and_wrong_types(section, key, value):
    """NaN compares false with everything, so ``m < 0`` checks let it through: every key of
    the config is tried with each bad value and must be refused naming itself."""
    with pytest.raises(ConfigError) as info:
        parse({section: {key: value}}, "robot.toml")
    assert f"{section}.{key}" in str(info.value), str(info.value)


def test_every_number_has_a_range():
    """Each number (and list of numbers) declares both ends of its range beside its field;
    baud is one of the SDK's rates."""
    for attr in _KEYS.values():
        default = getattr(RobotConfig(), attr)
        rule = rule_for(RobotConfig, attr)
        if isinstance(default, bool) or not isinstance(default, int | float | tuple):
            continue
        if attr == "baud":
            assert rule.choices, attr
        else:
            assert rule.low is not None and rule.high is not None, attr
        if isinstance(default, tuple):
            assert rule.size == len(default), attr
    assert rule_for(RobotConfig, "servos") is ANY  # checked across fields


@pytest.mark.parametrize(
    "change",
    [
        {"id": math.nan},
        {"id": -1},
        {"id": 10**12},
        {"offset": math.nan},
        {"offset": 10**12},
        {"inverted": "no"},
        {"dof": 1},
        {"model": math.inf},
    ],
)
def test_servo_entries_refuse_bad_numbers_and_types(change):
    with pytest.raises(ConfigError, match=r"servo"):
        parse(_servos(**change))


def test_non_finite_numbers_in_a_toml_file_are_refused(tmp_path):
    path = tmp_path / "robot.toml"
    for text, key in [
        ("[safety]\nposition_margin = [nan, 0.05, 0.05, 0.05, 0.05, 0.002]\n", "position_margin"),
        ("[control]\nrate_hz = nan\n", "control.rate_hz"),
        ("[control]\nmoving_speed = inf\n", "control.moving_speed"),
        ("[bus]\nlatency_timer_ms = nan\n", "bus.latency_timer_ms"),
        ("[control]\nreset_timeout = -inf\n", "control.reset_timeout"),
    ]:
        path.write_text(text)
        with pytest.raises(ConfigError, match=f"{key}.*finite number"):
            load_config(path)


def test_undecodable_and_unreadable_files_name_the_file(tmp_path, monkeypatch):
    path = tmp_path / "robot.toml"
    path.write_bytes(b'[bus]\nport = "/dev/tty\xff"\n')
    with pytest.raises(ConfigError, match=r"robot.toml is not UTF-8 text \(byte 22\)"):
        load_config(path)
    path.write_text("[bus]\n")

    def denied(self):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(type(path), "read_bytes", denied)
    with pytest.raises(ConfigError, match=r"cannot read the robot config .*robot.toml: Perm"):
        load_config(path)
