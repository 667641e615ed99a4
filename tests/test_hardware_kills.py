"""Random catchable signals at random times against the emulator: torque off every time.

``bench/robot_kills.py`` holds the harness (``--runs 100`` for the issue's target); here 20
runs with a fixed seed cover every signal of ``hardware.exits.SIGNALS`` and the double
Ctrl-C. Torque is checked on the emulator's own record of the bus after the runner process
has ended, and the exit status must be 128 + the signal's number.
"""

from __future__ import annotations

import signal

import bench_scripts

from hardware import exits


def _harness():
    return bench_scripts.load("robot_kills")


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
