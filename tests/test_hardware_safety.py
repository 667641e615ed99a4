"""Safety rules one by one, then a 10 000-action fuzz whose bus traffic is inspected."""

import time

import numpy as np
import pytest

from hardware.config import RobotConfig
from hardware.driver import Driver
from hardware.emulator import Emulator
from hardware.kinematics import end_effector
from hardware.safety import Safety, SafetyError
from hardware.ticks import TickMap

CONFIG = RobotConfig(latency_timer_ms=100.0, rate_hz=1.0)
BOUNDS = np.asarray(CONFIG.action_bounds)
LOW, HIGH = np.asarray(CONFIG.target_low), np.asarray(CONFIG.target_high)
WS_LOW, WS_HIGH = np.asarray(CONFIG.workspace_low), np.asarray(CONFIG.workspace_high)
RESET = np.asarray(CONFIG.reset_pose)


def test_actions_are_clipped_to_the_per_step_bound():
    cmd = Safety(CONFIG).command(RESET, np.array([5.0, -5, 0.5, 0, 0, -1]))
    assert np.allclose(cmd.target - RESET, [0.05, -0.025, 0.0125, 0, 0, -0.0005])
    assert cmd.clipped and not cmd.rejected


def test_non_finite_actions():
    cmd = Safety(CONFIG).command(RESET, np.array([np.nan, np.inf, -np.inf, 0, 0, 0]))
    assert np.allclose(cmd.target - RESET, [0, 0.025, -0.025, 0, 0, 0])


def test_targets_are_clipped_to_joint_limits():
    start = RESET.copy()
    start[4], start[5] = HIGH[4] - 0.01, LOW[5] + 0.0001
    cmd = Safety(CONFIG).command(start, np.array([0, 0, 0, 0, 1, -1]))
    assert cmd.target[4] == HIGH[4] and cmd.target[5] == LOW[5]


def test_workspace_leaving_moves_are_rejected_and_joints_stay():
    safety = Safety(CONFIG)
    q = RESET.copy()
    for _ in range(200):  # push joint_2 forward until the box edge stops it
        cmd = safety.command(q, np.array([0, 1, 0, 0, 0, 0]))
        if cmd.rejected:
            break
        q = cmd.target
    assert cmd.rejected and np.array_equal(cmd.target, q)
    assert safety.inside(end_effector(q))
    assert not safety.inside(end_effector(q + [0, BOUNDS[1], 0, 0, 0, 0]))


def test_switches_turn_rules_off():
    loose = CONFIG.with_overrides(clip_actions=False, clip_joints=False, check_workspace=False)
    cmd = Safety(loose).command(RESET, np.array([0, 100, 0, 0, 0, 0]))
    assert cmd.target[1] == pytest.approx(RESET[1] + 2.5) and not cmd.rejected


def test_check_pose():
    safety = Safety(CONFIG, TickMap(CONFIG))
    assert np.allclose(safety.check_pose(RESET), RESET, atol=0.003)
    with pytest.raises(SafetyError, match="workspace"):
        safety.check_pose(np.zeros(6) + [0, 0, 0, 0, 0, 0.01])
    with pytest.raises(SafetyError, match="limits"):
        Safety(CONFIG).check_pose(RESET + [4, 0, 0, 0, 0, 0])


def adversarial_actions(rng, n):
    """Uniform, huge, non-finite, and long constant pushes toward every limit and box face."""
    out = []
    while len(out) < n:
        kind = rng.integers(5)
        if kind == 0:
            out += list(rng.uniform(-1, 1, (50, 6)))
        elif kind == 1:
            out += list(rng.choice([-1e9, 1e9, 3.0, -3.0], (20, 6)))
        elif kind == 2:
            a = rng.uniform(-2, 2, (20, 6))
            a[rng.random((20, 6)) < 0.3] = np.nan
            a[rng.random((20, 6)) < 0.2] = np.inf
            a[rng.random((20, 6)) < 0.2] = -np.inf
            out += list(a)
        else:
            push = rng.choice([-1.0, 1.0], 6) * rng.uniform(0.5, 10, 6)
            out += [push] * int(rng.integers(50, 200))
    return np.asarray(out[:n])


def test_fuzz_nothing_unsafe_reaches_the_bus():
    rng = np.random.default_rng(0)
    actions = adversarial_actions(rng, 10_000)
    rejected = at_limit = 0
    with Emulator.for_config(CONFIG, transport="socket") as emu, Driver(CONFIG, emu.path) as drv:
        safety = Safety(CONFIG, drv.ticks)
        target = safety.check_pose(CONFIG.reset_pose)
        first = drv.write_goal(target)
        for a in actions:
            cmd = safety.command(target, a)
            drv.write_goal(cmd.target)
            rejected += cmd.rejected
            at_limit += np.any(
                np.isclose(cmd.target, LOW, atol=0.006) | np.isclose(cmd.target, HIGH, atol=0.006)
            )
            target = cmd.target
        # The emulator thread may lag the writer by thousands of packets on a loaded machine
        # (a read here could time out behind them): wait until it has handled them all.
        deadline = time.monotonic() + 120
        while len(emu.goal_writes()) < len(actions) + 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        writes = emu.goal_writes()
    assert len(writes) == len(actions) + 1
    ids = drv.ticks.ids
    ticks = np.array([[goals[i] for i in ids] for _, goals in writes])
    assert np.array_equal(ticks[0], first)
    q = drv.ticks.from_ticks(ticks)  # what the servos were told, back in joint units
    assert np.all(q >= LOW - 1e-12) and np.all(q <= HIGH + 1e-12), "joint limit on the bus"
    ee = end_effector(q)
    assert np.all((ee >= WS_LOW) & (ee <= WS_HIGH)), "workspace violation on the bus"
    assert np.all(np.abs(np.diff(q, axis=0)) <= BOUNDS + 1e-12), "per-step bound on the bus"
    assert rejected > 100 and at_limit > 100  # the fuzz did press on the box and the limits
