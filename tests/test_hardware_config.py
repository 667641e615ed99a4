"""Robot config: the shipped TOML equals the WidowX constants; malformed files name the key."""

import pytest

from hardware import widowx
from hardware.config import DEFAULT_PATH, ConfigError, RobotConfig, load_config, parse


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
        ({"control": {"torque_limit": 2000}}, ["torque_limit", "1..1023"]),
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
        ("control", "reset_tolerance", 0.5, "(0, 0.2]"),
        ("control", "step_reference", "joints", "'command', 'measured'"),
        ("safety", "tracking_steps", 0, "at least 1"),
        ("safety", "tracking_error", [0.2] * 5 + [0.0], "tracking_error > 0"),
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
