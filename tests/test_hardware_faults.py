"""Faults of the line, the process and the policy against the emulator: whatever happens,
torque is off at the end as read on the bus, or the runner says it could not verify it.

Every check of torque uses the emulator's own state (``emu.torque()``), never the runner's
words; the runner's words are then checked against it.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time

import numpy as np
import pytest
from test_hardware_runner import FAST, fast_clock, make_policy, wait_torque_off

from hardware import exits
from hardware.config import ConfigError
from hardware.driver import Driver, PortBusy
from hardware.emulator import Emulator
from hardware.exits import SIGNALS, SignalGuard
from hardware.policy import PolicyFileError
from hardware.runner import RunFailed, Runner, SafetyStop

ALL_ON = dict.fromkeys(range(1, 7), 1)
ALL_OFF = dict.fromkeys(range(1, 7), 0)


@pytest.fixture
def emu():
    with Emulator.for_config(FAST, transport="socket") as e:
        yield e


def runner_for(emu, tmp_path, config=FAST, steps=200, **kwargs):
    policy = make_policy(tmp_path / "p.npz", steps=steps)
    return Runner(config, policy, "fixed", emu.path, clock=fast_clock, out=lambda s: 0, **kwargs)


def after_torque_on(emu, action, steps=5):
    """Run ``action`` from a thread once torque is on and ``steps`` step commands reached
    the bus (mid-episode, however slowly a loaded machine gets there)."""

    def wait_then_act():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if emu.torque() == ALL_ON and len(emu.goal_writes()) > steps:
                action()
                return
            time.sleep(0.002)

    thread = threading.Thread(target=wait_then_act, daemon=True)
    thread.start()
    return thread


def test_a_dropped_link_that_comes_back_ends_with_torque_read_back_off(emu, tmp_path):
    """The link drops mid-episode (a loose USB cable) and is back 0.3 s later: the write or
    read fails (EPIPE / closed socket: a comm fault, not a signal), the runner reopens the
    port, and torque off is read back from all six servos."""
    runner = runner_for(emu, tmp_path)
    after_torque_on(emu, lambda: emu.drop(down_for=0.3))
    with pytest.raises(RunFailed, match="stopped on a fault") as info:
        runner.run(1)
    assert "torque is off (read back on 6/6 servos)" in str(info.value)
    assert emu.torque() == ALL_OFF  # the bus agrees
    assert emu.connections >= 2  # it got there over a new connection


def test_a_port_that_never_comes_back_is_reported_loudly(emu, tmp_path):
    """The port vanished for good: nothing can be sent, the servos keep torque on, and the
    runner says exactly that instead of "torque is off"."""
    runner = runner_for(emu, tmp_path)
    gone = []
    after_torque_on(emu, lambda: (emu.drop(down_for=math.inf), gone.append(time.monotonic())))
    with pytest.raises(RunFailed) as info:
        runner.run(1)
    ended = time.monotonic()
    message = str(info.value)
    assert (
        "TORQUE MAY BE ON: could not reach servos 1, 2, 3, 4, 5, 6 — switch off the 12 V "
        "supply or run `mjx-reach-robot stop`" in message
    )
    assert "torque is off" not in message
    assert emu.torque() == ALL_ON  # true: nothing got through
    # comm fault (two tries) + read-back deadline + one transaction, plus slack for load
    bound = 2 * FAST.transaction_timeout + FAST.shutdown_timeout + FAST.transaction_timeout
    assert ended - gone[0] < bound + 5.0


def test_a_babbling_line_is_a_fault_within_the_watchdog_bound(emu, tmp_path):
    """A stream of 0xFF keeps the SDK's receive loop going until the transaction watchdog
    ends the try (or, where a loaded host reads the stream with a gap, the SDK's timeout
    ends it after hundreds of bytes: the same babbling line). The jammed line lets no torque
    off through: the runner says it cannot verify, and the bus shows it was right not to
    claim otherwise."""
    runner = runner_for(emu, tmp_path)
    started = []
    after_torque_on(emu, lambda: (emu.babble(), started.append(time.monotonic())))
    with pytest.raises(RunFailed, match="babbling line") as info:
        runner.run(1)
    ended = time.monotonic()
    assert "TORQUE MAY BE ON" in str(info.value) and "torque is off" not in str(info.value)
    assert emu.torque() == ALL_ON
    bound = (FAST.retries + 1) * FAST.transaction_timeout + FAST.shutdown_timeout
    assert ended - started[0] < bound + FAST.transaction_timeout + 5.0
    emu.quiet()


def test_a_line_that_babbles_for_a_second_is_read_back_off_once_it_clears(emu, tmp_path):
    config = FAST.with_overrides(shutdown_timeout=6.0)
    runner = runner_for(emu, tmp_path, config)
    after_torque_on(emu, lambda: emu.babble(1.0))
    with pytest.raises(RunFailed, match="babbling line") as info:
        runner.run(1)
    assert "torque is off (read back on 6/6 servos)" in str(info.value)
    assert emu.torque() == ALL_OFF


def test_stop_on_a_babbling_line_reports_within_its_bound(emu):
    drv = Driver(FAST, emu.path).open()
    drv.enable_torque()
    drv.release()  # as after kill -9: torque on, port and lock gone
    emu.babble()
    start = time.monotonic()
    state = Driver(FAST, emu.path).stop_all()
    took = time.monotonic() - start
    assert not state.verified and state.unreached and "TORQUE MAY BE ON" in state.describe()
    assert took < FAST.shutdown_timeout + FAST.transaction_timeout + 3.0
    emu.quiet()
    assert Driver(FAST, emu.path).stop_all().verified  # once it clears, stop confirms
    assert emu.torque() == ALL_OFF


def test_latency_spikes_on_every_reply_end_consistently(emu, tmp_path):
    """Every reply of servo 2 comes 0.5 s late (beyond the packet timeout): a comm fault;
    what the runner says about torque matches the bus."""
    runner = runner_for(emu, tmp_path)
    after_torque_on(emu, lambda: emu.inject(2, "latency", delay=0.5))
    with pytest.raises(RunFailed) as info:
        runner.run(1)
    torque = info.value.torque
    if torque.verified:
        assert emu.torque() == ALL_OFF
    else:
        assert 2 in torque.unreached and "TORQUE MAY BE ON" in str(info.value)
        wait_torque_off(emu)  # the broadcast needs no reply: it did arrive


def test_a_second_runner_on_the_port_is_refused_with_the_holders_pid(emu, tmp_path):
    holder = Driver(FAST, emu.path).open()  # what a running runner holds
    sent = len(emu.received)
    second = runner_for(emu, tmp_path)
    with pytest.raises(PortBusy, match=rf"in use by another mjx-reach-robot \(pid {os.getpid()}"):
        second.run(1)
    time.sleep(0.05)
    assert len(emu.received) == sent and emu.connections == 1  # it never touched the bus
    holder.close()
    runner_for(emu, tmp_path, steps=2).run(1)  # free again once the holder is gone


def test_a_policy_too_slow_for_the_period_is_refused_before_the_port_opens(emu, tmp_path):
    policy = make_policy(tmp_path / "p.npz")

    class Slow:  # the loaded policy, 50 ms a forward pass: twice the 10 Hz budget of 25 ms
        meta, obs_size, action_size = policy.meta, policy.obs_size, policy.action_size

        @staticmethod
        def act(obs):
            time.sleep(0.05)
            return policy.act(obs)

    config = FAST.with_overrides(rate_hz=10.0, latency_timer_ms=16.0)
    with pytest.raises(PolicyFileError, match=r"forward pass takes \d+\.\d ms.*policy_budget"):
        Runner(config, Slow, "fixed", emu.path)
    assert len(emu.received) == 0


def test_a_real_network_too_big_for_the_period_is_refused_and_a_small_one_passes(tmp_path):
    """Timed on the real forward pass: at 100 Hz with a 5 % budget (0.5 ms), two 4096-wide
    hidden layers (16.8 M float64 weights, 134 MB to read per step: more than a CPU cache
    holds, so memory bandwidth alone keeps it over the budget) do not fit; a 16-unit one
    (0.04 ms here) does. A 1024-wide pair (8 MB) fit an EPYC's 32 MB L3 and, on a quiet
    moment, the budget."""
    config = FAST.with_overrides(rate_hz=100.0, latency_timer_ms=1.0, policy_budget=0.05)
    big = make_policy(tmp_path / "big.npz", hidden=(4096, 4096))
    with pytest.raises(PolicyFileError, match=r"forward pass takes .* 0\.05 of the 10 ms"):
        Runner(config, big, "fixed", "/dev/null")
    small = make_policy(tmp_path / "small.npz")
    assert Runner(config, small, "fixed", "/dev/null").forward_time < 0.0005


def test_a_policy_that_is_nan_away_from_the_reset_pose_never_gets_torque(emu, tmp_path):
    policy = make_policy(tmp_path / "p.npz")

    class NanElsewhere:  # finite at the reset pose, NaN once joint_1 leaves +-1 rad
        meta, obs_size, action_size = policy.meta, policy.obs_size, policy.action_size

        @staticmethod
        def act(obs):
            action = policy.act(obs)
            return action * np.nan if abs(obs[3]) > 1.0 else action  # obs: ee, joints, goal

    with pytest.raises(PolicyFileError, match=r"test action at joints \[.*not 6 finite"):
        Runner(FAST, NanElsewhere, "fixed", emu.path)
    assert len(emu.received) == 0


def test_dropping_one_reply_in_five_stops_on_the_control_rate(emu, tmp_path):
    """Each lost reply costs a packet timeout (4 periods of the 20x loop clock): the rate is
    off by far more than 10 %, and the run stops with torque read back off."""
    config = FAST.with_overrides(rate_tolerance=0.1, rate_window=10)
    runner = runner_for(emu, tmp_path, config)
    emu.inject(3, "timeout", after=30, every=5)
    with pytest.raises(SafetyStop, match=r"control loop ran at \d+\.\d+ Hz over the last 10"):
        runner.run(1)
    assert emu.torque() == ALL_OFF
    assert runner.torque.verified


def test_a_lossy_servo_stops_on_the_loss_check_while_the_rate_holds(emu, tmp_path):
    """One reply in two of servo 3 lost: every retry gets through and the rate check is set
    wide, but 1 try in 8 fails, over bus.loss_tolerance's 5 %: a safety stop naming the
    servo, with torque read back off. Counted in tries, so no machine's timing changes it."""
    config = FAST.with_overrides(rate_tolerance=5.0, rate_window=10)
    runner = runner_for(emu, tmp_path, config)
    emu.inject(3, "timeout", after=30, every=2)
    with pytest.raises(
        SafetyStop,
        match=r"packet tries of the last 10 steps failed .*"
        r"servo 3 \(joint_3\) \d+\), more than bus.loss_tolerance = 0.05",
    ):
        runner.run(1)
    assert emu.torque() == ALL_OFF
    assert runner.torque.verified


def test_a_lost_reply_now_and_then_stays_under_the_loss_tolerance(emu, tmp_path):
    """One lost reply in 40 tries of servo 3 (about 1 try in 280) is absorbed by the retry
    and stays under bus.loss_tolerance: the episode runs to its end."""
    config = FAST.with_overrides(rate_tolerance=5.0, rate_window=10)
    runner = runner_for(emu, tmp_path, config, steps=60)
    emu.inject(3, "timeout", after=30, every=40)
    metrics = runner.run(1)
    assert metrics["episodes"] == 1 and metrics["failed_tries"]["3"] >= 1
    assert metrics["failed_tries"]["3"] / metrics["packet_tries"] < 0.01
    assert runner.torque.verified


def test_the_step_watchdog_turns_torque_off_while_the_loop_is_stuck(tmp_path):
    """The policy hangs mid-episode: the watchdog thread broadcasts torque off while the
    main thread is still stuck (the hang waits for it on the bus, up to 60 s), not before
    the step bound, and the run then ends as a fault with torque read back off."""
    policy = make_policy(tmp_path / "p.npz", steps=200)
    calls, seen = [0], {}

    class Hangs:
        meta, obs_size, action_size = policy.meta, policy.obs_size, policy.action_size

        @staticmethod
        def act(obs):
            calls[0] += 1
            if calls[0] == 65 + 10:  # after the 65 probes, the 10th step
                start = time.monotonic()
                while emu.torque() != ALL_OFF and time.monotonic() - start < 60:
                    time.sleep(0.01)
                seen["after"] = time.monotonic() - start
                seen["torque"] = emu.torque()  # still inside the stuck call
            return policy.act(obs)

    with Emulator.for_config(FAST, transport="socket") as emu:
        runner = Runner(FAST, Hangs, "fixed", emu.path, clock=fast_clock, out=lambda s: 0)
        with pytest.raises(RunFailed, match="step watchdog") as info:
            runner.run(1)
        assert seen["torque"] == ALL_OFF
        assert seen["after"] >= 0.9 * FAST.step_timeout  # the kick came just before the call
        assert "torque is off (read back on 6/6 servos)" in str(info.value)
        assert emu.torque() == ALL_OFF


def test_an_unwritable_log_dir_is_refused_before_the_port_opens(emu, tmp_path):
    (tmp_path / "file").write_text("x")
    runner = runner_for(emu, tmp_path, log_dir=tmp_path / "file" / "logs")
    with pytest.raises(ConfigError, match="--log .*cannot create or write it"):
        runner.run(1)
    assert len(emu.received) == 0


def test_a_log_dir_without_room_for_the_run_is_refused(emu, tmp_path, monkeypatch):
    import shutil

    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage._replace(free=100_000))
    runner = runner_for(emu, tmp_path, log_dir=tmp_path / "logs")
    with pytest.raises(ConfigError, match=r"0\.1 MB free, the logs of 20 episodes need"):
        runner.run(20)
    assert len(emu.received) == 0


def test_sigpipe_is_a_comm_fault_not_a_stop_signal():
    assert signal.SIGPIPE not in SIGNALS and 128 + signal.SIGPIPE not in exits.CODES
    before = signal.getsignal(signal.SIGPIPE)
    with SignalGuard():
        assert signal.getsignal(signal.SIGPIPE) == signal.SIG_IGN  # EPIPE comes back instead
        os.kill(os.getpid(), signal.SIGPIPE)  # a stray one does not stop the run
    assert signal.getsignal(signal.SIGPIPE) == before


def test_the_exit_code_table_documents_the_unverified_torque():
    assert exits.CODES[exits.TORQUE_UNKNOWN].startswith("TORQUE MAY BE ON")
    assert all("read back" in text for code, text in exits.CODES.items() if code in (0, 1, 3))
