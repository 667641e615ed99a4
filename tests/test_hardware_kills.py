"""Random catchable signals at random times, and faults of the line, against the emulator.

``bench/robot_kills.py`` holds the harness (``--runs 100`` for the issue's target); here 20
runs with a fixed seed cover every signal of ``hardware.exits.SIGNALS`` and the double
Ctrl-C. Torque is checked on the emulator's own record of the bus after the runner process
has ended, and the exit status must be 128 + the signal's number. The fault runs check the
runner's claim about torque against the emulator's torque state.
"""

from __future__ import annotations

import signal

import bench_scripts
import pytest

from hardware import exits


def _harness():
    return bench_scripts.load("robot_kills")


@pytest.mark.slow  # a minute on a loaded 2-core machine; the double Ctrl-C test stays fast
def test_20_random_kills_leave_torque_off():
    harness = _harness()
    results = harness.kill_runs(20, seed=0)
    assert [r for r in results if not r["torque_off"]] == []
    assert [r for r in results if r["exit"] != r["expected_exit"]] == []
    mid_motion = [r for r in results if r["after"] == "torque"]
    assert len(mid_motion) >= 10 and all(r["torque_was_on"] for r in mid_motion)
    hit = {r["signal"] for r in results}
    assert len(hit) >= 6, hit  # the seed spreads the runs over the signals


def test_double_ctrl_c_still_exits_130_with_torque_off(tmp_path):
    harness = _harness()
    policy = harness.write_policy(tmp_path / "p.npz")
    toml = tmp_path / "robot.toml"
    toml.write_text(harness.TOML)
    with harness.Emulator.for_config(harness.CONFIG, transport="socket") as emu:
        for delay in (0.05, 0.2, 0.35):
            r = harness.kill_run(emu, policy, toml, harness.DOUBLE_CTRL_C, delay, after="torque")
            assert r["exit"] == exits.SIGNAL_BASE + signal.SIGINT, r
            assert r["torque_off"] and r["torque_was_on"], r


@pytest.mark.slow
def test_every_fault_ends_with_what_the_bus_shows():
    """Each fault of the line (dropped and back, gone, babbling, late or lost replies, a servo
    gone) and a second runner, against the runner as its own process: the runner's claim
    about torque is checked against the emulator's torque state after the process ended."""
    harness = _harness()
    results = {r["fault"]: r for r in harness.fault_runs()}
    assert [r for r in results.values() if not r["consistent"]] == []
    back = results["link dropped, back after 0.3 s"]
    assert back["exit"] == exits.FAULT and back["claim"] == "off" and back["torque_off"]
    for name in ("port gone for good", "babbling line"):  # nothing gets through: torque on
        r = results[name]
        assert r["exit"] == exits.TORQUE_UNKNOWN and r["claim"] == "may be on", (r, r["stderr"])
        assert not r["torque_off"], r
    assert results["babbling line for 3 s"]["claim"] == "off"  # read back once it cleared
    lossy = results["one reply in 2 of servo 3 lost"]
    assert lossy["exit"] == exits.SAFETY_STOP and lossy["claim"] == "off", lossy["stderr"]
    assert "bus.loss_tolerance" in lossy["stderr"][0] and "servo 3 (joint_3)" in lossy["stderr"][0]
    second = results[harness.SECOND_RUNNER]
    assert second["second_refused"] and second["second_exit"] == exits.REFUSED
    assert second["exit"] == exits.SIGNAL_BASE + signal.SIGTERM and second["torque_off"]
