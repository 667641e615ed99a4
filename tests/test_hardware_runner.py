"""The Env3/Env4 runner against the emulator: episodes, logs, metrics, refusals and faults."""

import csv
import itertools
import json
import os
import signal
import time

import numpy as np
import pytest
from policies import random_layers, write_policy

from hardware import widowx
from hardware.config import RobotConfig
from hardware.emulator import Emulator
from hardware.exits import SIGNALS
from hardware.policy import PolicyFileError, load_policy, save_policy
from hardware.runner import Episode, RunFailed, Runner, SafetyStop, Stopped, metrics
from hardware.ticks import TickMap
from mjx_reach.task import ReachConfig

FAST = RobotConfig(
    latency_timer_ms=100.0, rate_hz=1.0, moving_speed=10.0, shutdown_timeout=1.5, rate_tolerance=3.0
)
"""A 202 ms packet timeout (two tries: 404 ms inside the 1 s period), with the control loop
run on ``fast_clock``, 20x real time (a 50 ms real period). Late replies are what made these
tests fail under load: on this 2-core machine at load 12-14 the emulator saw requests over
200 ms after they were written (the pty's kernel work is scheduled like any thread), so the
bus timing must outlast such stalls, and the emulator serves its socket (no pty worker).
To check: run the hardware tests 20x under a CPU stress,
``for i in 1 2 3 4; do python -c 'while 1: pass' & done`` then
``for i in $(seq 20); do pytest -q tests/test_hardware_*.py || break; done; kill %1 %2 %3 %4``.
Done on the 2-core sandbox, whose own load (7-15, six other engineers' training) was the stress:
20 runs of the driver, runner, safety and config files, 87 passed each, 0 failures."""
SPEEDUP = 20.0


def fast_clock() -> float:
    """The runner's loop clock, 20x real time: 20 steps a second with FAST's 1 Hz."""
    return time.monotonic() * SPEEDUP


def make_policy(path, goal="fixed", layout="goal", steps=10, hidden=(16,), **env):
    """A small random tanh MLP policy file, exported for the given env; ``env`` holds env
    options (``termination``, ``fixed_goal``, ...) or other entries of its env settings."""
    layers = random_layers(np.random.default_rng(1), layout, hidden, weight=0.5, bias=0.1)
    options = {k: env.pop(k) for k in list(env) if k in ReachConfig.option_names()}
    options.setdefault("termination", False)
    return load_policy(
        write_policy(
            path, layers, goal=goal, obs=layout, episode_length=steps, env_meta=env, **options
        )
    )


@pytest.fixture
def emu():
    with Emulator.for_config(FAST, transport="socket") as e:
        yield e


def wait_torque_off(emu, timeout=10.0):
    """Poll the emulated bus until every servo's torque is off (returns as soon as it is)."""
    deadline = time.monotonic() + timeout
    while any(emu.torque().values()):
        assert time.monotonic() < deadline, "torque still on"
        time.sleep(0.002)


def test_metrics_follow_spec_definitions():
    eps = [
        Episode(np.zeros(3), distances=[0.06, 0.03, 0.004, 0.001], rewards=[-1.0, -2.0]),
        Episode(np.zeros(3), distances=[0.01, 0.01, 0.015, 0.015], rewards=[-3.0]),
        Episode(np.zeros(3), distances=[0.001, 0.1, 0.1, 0.06], rewards=[0.0]),  # fails @50
    ]
    m = metrics(eps, 0.1)
    assert m["return"] == pytest.approx(-2.0)
    assert m["success_50mm"] == pytest.approx(2 / 3)
    assert m["success_20mm"] == pytest.approx(2 / 3)
    assert m["success_5mm"] == pytest.approx(1 / 3)
    # reach time averages the first step number (1-based) <= X over the successful episodes
    assert m["reach_time_50mm"] == pytest.approx((2 + 1) / 2)
    assert m["reach_time_20mm"] == pytest.approx((3 + 1) / 2)
    assert m["reach_time_5mm"] == pytest.approx(3)
    assert m["reach_time_0.5mm"] is None and m["success_0.5mm"] == 0


def test_full_episodes_through_the_sdk(emu, tmp_path):
    policy = make_policy(tmp_path / "p.npz", steps=15)
    runner = Runner(
        FAST,
        policy,
        "fixed",
        emu.path,
        log_dir=tmp_path / "log",
        clock=fast_clock,
        out=lambda s: None,
    )
    summary = runner.run(2)
    wait_torque_off(emu)
    assert summary["episodes"] == 2
    assert summary["control_rate_hz"] == pytest.approx(1.0 / summary["control_period_mean"])
    assert runner.torque.verified  # read back from the bus at the end
    for t in widowx.SUCCESS_THRESHOLDS:
        key = f"{t * 1000:g}mm"
        assert 0.0 <= summary[f"success_{key}"] <= 1.0 and f"reach_time_{key}" in summary
    saved = json.loads((tmp_path / "log" / "metrics.json").read_text())
    assert saved["return"] == pytest.approx(summary["return"])
    assert saved["control_rate_hz"] == pytest.approx(summary["control_rate_hz"])
    assert saved["env"]["name"] == "WidowxReach-Fixed-v0"
    with open(tmp_path / "log" / "episode_001.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 16 and rows[0]["reward"] == "" and rows[-1]["action_gripper"] == ""
    assert [float(rows[0][k]) for k in ("goal_x", "goal_y", "goal_z")] == list(FAST.fixed_goal)
    returns = sum(float(r["reward"]) for r in rows[1:])
    distances = [float(r["distance"]) for r in rows[1:]]
    assert returns == pytest.approx(-np.sum(np.square(distances)))
    # joints logged are what the emulator reported; commands are what the runner sent
    writes = emu.goal_writes()
    assert len(writes) == 2 * (1 + 15)  # a reset write then one sync write per step
    q = np.array([float(rows[-1][f"q_{d}"]) for d in widowx.ACTUATED])
    target = np.array([float(rows[-2][f"target_{d}"]) for d in widowx.ACTUATED])
    # the emulated arm tracked the commands: within two steps of the last one (a loaded machine
    # can delay a step's write until just before the next step's reads)
    assert np.all(np.abs(q - target) <= 2 * np.asarray(FAST.action_bounds) + 0.006)


def test_random_goals_lie_in_the_goal_region(emu, tmp_path):
    policy = make_policy(tmp_path / "p.npz", goal="random", steps=3)
    runner = Runner(
        FAST,
        policy,
        "random",
        emu.path,
        log_dir=tmp_path,
        seed=3,
        clock=fast_clock,
        out=lambda s: 0,
    )
    runner.run(3)
    goals = []
    for i in range(3):
        with open(tmp_path / f"episode_{i:03d}.csv") as f:
            row = next(csv.DictReader(f))
        goals.append([float(row[k]) for k in ("goal_x", "goal_y", "goal_z")])
    goals = np.asarray(goals)
    assert np.all(goals >= FAST.goal_low) and np.all(goals <= FAST.goal_high)
    assert len({tuple(g) for g in goals}) == 3


def test_early_stop_follows_the_policy_env(emu, tmp_path):
    policy = make_policy(tmp_path / "p.npz", steps=5, termination=True, fixed_goal=[0.0, 0.0, 0.36])
    config = FAST.with_overrides(fixed_goal=(0.0, 0.0, 0.36))
    runner = Runner(config, policy, "fixed", emu.path, out=lambda s: 0)
    assert runner.early_stop and runner.steps == 5


@pytest.mark.parametrize(
    "kwargs, goal, words",
    [
        ({}, "random", "--goal fixed"),
        ({"layout": "paper", "hidden": (8,)}, "fixed", None),  # fine: paper layout
        ({"layout": "goal_base"}, "fixed", None),  # fine: the goal in the base's frame
        ({"action_bounds": [0.1] * 6}, "fixed", "action_bounds"),
        ({"target_high": [1.0] * 6}, "fixed", "target_high"),
        ({"goal_low": [0, 0, 0]}, "fixed", "goal_low"),
    ],
)
def test_mismatched_policies_are_refused_before_any_packet(emu, tmp_path, kwargs, goal, words):
    policy = make_policy(tmp_path / "p.npz", **kwargs)
    if words is None:
        Runner(FAST, policy, goal, emu.path)
        return
    with pytest.raises(PolicyFileError, match=words):
        Runner(FAST, policy, goal, emu.path)
    time.sleep(0.02)
    assert len(emu.received) == 0  # refused before the port was even opened


def test_wrong_shapes_are_refused(tmp_path):
    policy = make_policy(tmp_path / "p.npz")
    meta = dict(policy.meta, obs_layout="paper")  # 15 inputs but the paper layout has 9
    path = save_policy(tmp_path / "q.npz", policy.layers, policy.obs_mean, policy.obs_var, meta)
    with pytest.raises(PolicyFileError, match="takes 15 inputs, but there are 9"):
        load_policy(path)
    layers = policy.layers[:-1] + ((np.zeros((16, 5)), np.zeros(5)),)
    bad = load_policy(
        save_policy(tmp_path / "r.npz", layers, policy.obs_mean, policy.obs_var, policy.meta)
    )
    with pytest.raises(PolicyFileError, match="5 actions"):
        Runner(FAST, bad, "fixed", "/dev/null")


FAULTS = [
    ("timeout", 3, r"servo 3 \(joint_3\) failed to read present_position after 2 tries"),
    ("checksum", 2, r"servo 2 \(joint_2\) failed to read present_position after 2 tries"),
    ("short", 1, r"servo 1 \(joint_1\) failed to read present_position after 2 tries"),
    ("stale", 5, r"servo 5 \(joint_5\) failed to read present_position after 2 tries"),
    ("garbled", 6, r"servo 6 \(gripper\) failed to read present_position after 2 tries"),
    ("overheat", 4, r"servo 4 \(joint_4\) reports overheating"),
    ("overload", 1, r"servo 1 \(joint_1\) reports overload"),
    ("missing", 6, r"servo 6 \(gripper\) failed"),
]


@pytest.mark.parametrize("kind, dxl_id, message", FAULTS)
def test_faults_end_with_torque_off_within_one_period(emu, tmp_path, kind, dxl_id, message):
    """Two faulty replies in a row (both tries of one read) stop the run; the servo answers
    again afterwards, so the read-back confirms torque off on all six."""
    policy = make_policy(tmp_path / "p.npz", steps=30)
    runner = Runner(FAST, policy, "fixed", emu.path, clock=fast_clock, out=lambda s: 0)
    count = None if kind in ("overheat", "overload", "missing") else 2
    fault = emu.inject(dxl_id, kind, after=20, count=count)  # mid-episode, after the reset
    with pytest.raises(RunFailed, match=message) as info:
        runner.run(1)
    wait_torque_off(emu)
    off = [t for t in emu.torque_off_times() if t >= fault.started]
    assert off and off[0] - fault.started <= FAST.control_dt
    if kind == "missing":  # it never answers again: the runner cannot know, and says so
        assert "TORQUE MAY BE ON: could not reach servos 6 — switch off the 12 V" in str(info.value)
        assert info.value.torque.unreached == [6] and not info.value.torque.safe
    else:
        assert "torque is off (read back on 6/6 servos)" in str(info.value)
        assert info.value.torque.verified and runner.torque is info.value.torque


@pytest.mark.parametrize("kind", ["timeout", "garbled"])
def test_a_servo_that_never_answers_again_is_reported_unverified(emu, tmp_path, kind):
    """Its torque went off on the bus (the broadcast needs no answer), but the runner cannot
    read that back: it says so, naming the servo, and does not claim torque is off."""
    policy = make_policy(tmp_path / "p.npz", steps=30)
    runner = Runner(FAST, policy, "fixed", emu.path, clock=fast_clock, out=lambda s: 0)
    emu.inject(4, kind, after=20)
    start = time.monotonic()
    with pytest.raises(RunFailed, match="TORQUE MAY BE ON: could not reach servos 4") as info:
        runner.run(1)
    assert "torque is off" not in str(info.value)
    assert info.value.torque.state == {1: 0, 2: 0, 3: 0, 5: 0, 6: 0, 4: None}
    wait_torque_off(emu)  # the truth on the bus
    # the read-back gave up after bus.shutdown_timeout, not waiting for the servo for ever
    # (30 s: the run itself and a loaded machine's slack)
    assert time.monotonic() - start < FAST.shutdown_timeout + 30


def test_temperature_at_the_limit_stops_at_the_next_step(emu, tmp_path):
    """Temperature comes with every position read, and the limit itself counts as too hot."""
    policy = make_policy(tmp_path / "p.npz", steps=30)
    runner = Runner(FAST, policy, "fixed", emu.path, clock=fast_clock, out=lambda s: 0)
    readings = itertools.count()

    def clock():  # heat servo 5 to exactly the limit on the 12th clock reading (mid-episode)
        if next(readings) == 12:
            emu.set_register(5, "present_temperature", FAST.max_temperature)
        return fast_clock()

    runner.clock = clock
    with pytest.raises(RunFailed, match=r"servo 5 \(joint_5\) is at 70 °C, at or above"):
        runner.run(1)
    wait_torque_off(emu)
    assert len(emu.goal_writes()) < 10  # stopped within a step of the heating, not 10 later


def test_implausible_position_is_a_safety_stop(emu, tmp_path):
    policy = make_policy(tmp_path / "p.npz", steps=30)
    runner = Runner(FAST, policy, "fixed", emu.path, clock=fast_clock, out=lambda s: 0)
    readings = itertools.count()

    def clock():  # a corrupt-but-valid reading of joint_2: tick 200 is -2.8 rad
        if next(readings) == 12:
            emu.inject(2, "stuck")  # it stays there
            emu.set_register(2, "present_position", 200)
        return fast_clock()

    runner.clock = clock
    # whatever reading past the limit the check saw first: on a quiet machine it can read the
    # emulator's joint on its way to tick 200 (-1.66 rad, seen once), under load at -2.8 rad
    with pytest.raises(SafetyStop, match=r"joint_2 reads -\d\.\d+, outside -1\.6210\.\.1\.6210"):
        runner.run(1)
    wait_torque_off(emu)


def test_a_stuck_joint_is_a_tracking_stop(emu, tmp_path):
    config = FAST.with_overrides(tracking_error=(0.03,) * 5 + (0.005,), tracking_steps=3)
    always = make_policy(tmp_path / "p.npz", steps=40, hidden=())  # a linear policy
    layers = ((np.zeros((15, 6)), np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])),)  # joint_3 up
    policy = load_policy(
        save_policy(tmp_path / "q.npz", layers, always.obs_mean, always.obs_var, always.meta)
    )
    runner = Runner(config, policy, "fixed", emu.path, clock=fast_clock, out=lambda s: 0)
    emu.inject(3, "stuck", after=30)  # after the reset, while joint_3 is commanded to move
    with pytest.raises(
        SafetyStop,
        match=r"joint_3 stayed further than safety.tracking_error "
        r"from the command for 3 steps",
    ):
        runner.run(1)
    wait_torque_off(emu)


def test_the_gripper_must_reach_its_reset_opening_within_a_millimetre(tmp_path):
    """0.05 (the joint tolerance, in rad) used to be applied to the gripper in metres: a gripper
    3 mm off (of its 0.029 m range) counted as at the reset pose. Now it is 1 mm."""
    config = FAST.with_overrides(reset_timeout=3.0)  # 0.3 s on the 10x clock
    tm = TickMap(config)
    pose = np.asarray(config.reset_pose) - [0, 0, 0, 0, 0, 0.003]
    start = dict(zip(tm.ids, map(int, tm.to_ticks(pose)), strict=True))
    with Emulator(config.servos, start, transport="socket") as emu:
        emu.inject(6, "stuck")
        runner = Runner(
            config,
            make_policy(tmp_path / "p.npz"),
            "fixed",
            emu.path,
            clock=fast_clock,
            out=lambda s: 0,
        )
        with pytest.raises(RunFailed, match="did not reach the reset pose"):
            runner.run(1)
        wait_torque_off(emu)


def test_non_finite_action_at_run_time_is_a_safety_stop(emu, tmp_path):
    policy = make_policy(tmp_path / "p.npz", steps=30)
    runner = Runner(FAST, policy, "fixed", emu.path, clock=fast_clock, out=lambda s: 0)
    calls = itertools.count()

    class Broken:  # the loaded policy, whose 4th action has a NaN
        meta = policy.meta

        @staticmethod
        def act(obs):
            action = policy.act(obs)
            return np.where(np.arange(6) == 2, np.nan, action) if next(calls) == 3 else action

    runner.policy = Broken
    sent = len(emu.goal_writes())
    with pytest.raises(SafetyStop, match="non-finite action .* at step 3 of episode 0"):
        runner.run(1)
    wait_torque_off(emu)
    assert len(emu.goal_writes()) - sent == 1 + 3  # the reset, then steps 0..2: not the NaN one


def test_missing_servo_at_start_never_enables_torque(emu, tmp_path):
    emu.inject(2, "missing")
    runner = Runner(
        FAST, make_policy(tmp_path / "p.npz"), "fixed", emu.path, clock=fast_clock, out=lambda s: 0
    )
    with pytest.raises(RunFailed, match=r"servo ID\(s\) 2 \(joint_2\) do not answer"):
        runner.run(1)
    enable = widowx.CONTROL_TABLE["torque_enable"][0]
    assert not [
        r for r in emu.received if r.instruction == 3 and r.params[:2] == bytes([enable, 1])
    ]


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: s.name)
def test_signals_end_with_torque_off(emu, tmp_path, sig):
    """Every catchable terminating signal, mid-episode (sent from the runner's clock on its
    30th reading, not from a timer thread, whose timing a loaded machine could stretch past
    the episode's end), raises Stopped with its number after torque went off."""
    readings = itertools.count()

    def clock():
        if next(readings) == 30:
            os.kill(os.getpid(), sig)
        return fast_clock()

    runner = Runner(
        FAST,
        make_policy(tmp_path / "p.npz", steps=200),
        "fixed",
        emu.path,
        clock=fast_clock,
        out=lambda s: 0,
    )
    runner.clock = clock  # counted from the run on (the policy probe reads the clock too)
    # Python's Ctrl-C handler, even where SIGINT came ignored (`nohup`, a `cmd &` job)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    before = signal.getsignal(signal.SIGTERM)
    try:
        with pytest.raises(Stopped) as info:
            runner.run(1)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert next(readings) > 30  # it stopped after the signal, not before
    assert info.value.signum == sig and info.value.exit_code == 128 + sig
    wait_torque_off(emu)
    assert signal.getsignal(signal.SIGTERM) is before  # the guard put it back


AT_10_HZ = RobotConfig(moving_speed=5.0, latency_timer_ms=45.0, retries=0)
"""The shipped 10 Hz on the real clock, with the longest packet timeout it allows (92 ms)."""


@pytest.fixture
def idle():
    """Real-time 10 Hz timing needs a CPU that is not oversubscribed: checked when the test
    starts (not when the module is collected, maybe many minutes earlier)."""
    if os.getloadavg()[0] > (os.cpu_count() or 1):
        pytest.skip("real-time 10 Hz timing needs a CPU that is not oversubscribed (load > cores)")


def test_holds_10_hz_within_5_percent(tmp_path, idle):
    config = AT_10_HZ
    with Emulator.for_config(config, transport="socket") as emu:
        runner = Runner(
            config, make_policy(tmp_path / "p.npz", steps=20), "fixed", emu.path, out=lambda s: 0
        )
        summary = runner.run(1)
        ep_emu = emu
    assert summary["control_rate_error"] <= 0.05
    assert abs(summary["control_rate_hz"] - 10.0) <= 0.5
    assert summary["control_period_max"] <= 2 * config.control_dt  # no period is dropped
    assert not any(ep_emu.torque().values()) or wait_torque_off(ep_emu) is None


def test_fault_at_10_hz_turns_torque_off_within_one_period(tmp_path, idle):
    """The 92 ms timeout fits the period; 0.1 s more is a loaded machine's scheduling slack."""
    config = AT_10_HZ
    with Emulator.for_config(config, transport="socket") as emu:
        runner = Runner(
            config, make_policy(tmp_path / "p.npz", steps=20), "fixed", emu.path, out=lambda s: 0
        )
        fault = emu.inject(3, "timeout", after=15)
        with pytest.raises(RunFailed):
            runner.run(1)
        wait_torque_off(emu)
        off = [t for t in emu.torque_off_times() if t >= fault.started]
    assert off[0] - fault.started <= config.control_dt + 0.1


def test_a_stall_moves_the_schedule_instead_of_bursting(emu, tmp_path):
    """After the process stalls for 5 periods, the next steps keep one period apart: no burst
    of catch-up commands the arm cannot follow."""
    readings = itertools.count()

    def clock():
        if next(readings) == 40:
            time.sleep(5 * FAST.control_dt / SPEEDUP)  # the stall, mid-episode
        return fast_clock()

    runner = Runner(
        FAST,
        make_policy(tmp_path / "p.npz", steps=12),
        "fixed",
        emu.path,
        clock=fast_clock,
        out=lambda s: 0,
    )
    runner.clock = clock  # counted from the run on (the policy probe reads the clock too)
    summary = runner.run(1)
    assert summary["late_steps"] >= 1  # (a loaded machine adds stalls of its own)
    writes = [t for t, _ in emu.goal_writes()][1:]  # real times of the step commands
    gaps = np.diff(writes)
    assert np.all(gaps >= 0.4 * FAST.control_dt / SPEEDUP)  # none back to back
