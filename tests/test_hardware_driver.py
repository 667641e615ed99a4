"""Protocol 1.0 packets, rad<->tick conversion and the driver on the real dynamixel-sdk."""

import math
import os
import select
import socket
import time

import numpy as np
import pytest

from hardware import widowx
from hardware.config import RobotConfig, speed_units
from hardware.driver import CommError, Driver, DriverError, ServoAlarm
from hardware.emulator import Emulator, packet
from hardware.ticks import TickMap

FAST = RobotConfig(latency_timer_ms=100.0, rate_hz=1.0, moving_speed=5.0)


def eventually(check, timeout=10.0):
    """Poll ``check`` until true: broadcast packets get no reply to wait for (the timeout is
    generous for a loaded machine: the poll returns as soon as the condition holds)."""
    deadline = time.monotonic() + timeout
    while not check():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.002)


class Wire:
    """Raw bytes on the emulator's bus (its TCP socket), bypassing the SDK."""

    def __init__(self, emu):
        host, port = emu.path.removeprefix("socket://").split(":")
        self.sock = socket.create_connection((host, int(port)))

    def ask(self, raw: bytes, expect: int, wait: float = 1.0) -> bytes:
        self.sock.sendall(raw)
        got, deadline = b"", time.monotonic() + wait
        while len(got) < expect and time.monotonic() < deadline:
            if select.select([self.sock], [], [], 0.05)[0]:
                got += self.sock.recv(64)
        return got

    def close(self):
        self.sock.close()


@pytest.fixture
def emu():
    with Emulator.for_config(FAST, transport="socket") as e:
        yield e


@pytest.fixture
def wire(emu):
    w = Wire(emu)
    yield w
    w.close()


def test_packet_bytes_match_the_e_manual():
    assert packet(1, 1) == bytes([0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB])  # PING ID 1
    assert packet(1, 2, [43, 1]) == bytes([0xFF, 0xFF, 0x01, 0x04, 0x02, 0x2B, 0x01, 0xCC])


def test_ping_read_write_sync_write_round_trips(emu, wire):
    assert wire.ask(packet(1, 1), 6) == bytes([0xFF, 0xFF, 0x01, 0x02, 0x00, 0xFC])
    assert wire.ask(packet(2, 2, [0, 2]), 8) == packet(2, 0, [0x36, 0x01])  # MX-64: 310
    assert wire.ask(packet(5, 2, [0, 2]), 8) == packet(5, 0, [12, 0])  # AX-12A: 12
    assert wire.ask(packet(3, 3, [34, 0xFF, 0x01]), 6) == packet(3, 0)
    assert emu.register(3, "torque_limit") == 511
    sync = [30, 2, 1, 0x00, 0x08, 2, 0x10, 0x08]  # goal 2048 to ID 1, 2064 to ID 2
    assert wire.ask(packet(0xFE, 0x83, sync), 1, wait=0.1) == b""  # broadcast: no status packet
    assert emu.register(1, "goal_position") == 2048
    assert emu.register(2, "goal_position") == 2064
    assert emu.goal_writes()[-1][1] == {1: 2048, 2: 2064}


def test_corrupt_instruction_gets_the_checksum_bit(wire):
    bad = bytearray(packet(1, 2, [36, 2]))
    bad[-1] ^= 0x55
    reply = wire.ask(bytes(bad), 6)
    assert reply[4] == 16  # ERRBIT_CHECKSUM


def test_unknown_id_is_silent(wire):
    assert wire.ask(packet(42, 1), 6, wait=0.1) == b""


def test_ticks_by_hand():
    tm = TickMap(RobotConfig())
    # joint_1 MX-28: 2048 = 0 rad, 4096 ticks per turn.
    q = tm.from_ticks([2048, 2048, 2048, 2048, 512, 512])
    assert np.allclose(q, [0, 0, 0, 0, 0, 0.002])
    q = tm.from_ticks([3072, 3072, 3072, 1024, 1023, 812])
    assert q[0] == pytest.approx(math.pi / 2)  # 1024 ticks = 90°
    assert q[1] == pytest.approx(math.pi / 2)
    assert q[2] == pytest.approx(-math.pi / 2)  # joint_3 is inverted
    assert q[3] == pytest.approx(math.pi / 2)  # joint_4 is inverted
    assert q[4] == pytest.approx(math.radians(511 * 300 / 1024))  # AX: 1024 per 300°
    assert q[5] == pytest.approx(0.031)  # gripper fully open
    ticks = tm.to_ticks([math.pi / 4, -math.pi / 4, math.pi / 4, 0.5, -math.radians(150), 0.0165])
    assert list(ticks) == [2560, 1536, 1536, 2048 - round(0.5 / (2 * math.pi / 4096)), 1, 662]


def test_offsets_and_limit_safe_rounding():
    c = RobotConfig()
    servos = list(c.servos)
    servos[0] = servos[0].__class__("joint_1", 1, "MX-28", offset=10)
    tm = TickMap(c.with_overrides(servos=tuple(servos)))
    assert tm.to_ticks([0, 0, 0, 0, 0, 0.01])[0] == 2058
    # a target at the limit never rounds past it
    plain = TickMap(c)
    high = plain.quantize(np.asarray(c.target_high))
    low = plain.quantize(np.asarray(c.target_low))
    assert np.all(high <= np.asarray(c.target_high)) and np.all(low >= np.asarray(c.target_low))
    for far in (1e6, -1e6):
        ticks = plain.to_ticks(np.full(6, far))
        assert np.all((ticks >= plain.tick_low) & (ticks <= plain.tick_high))
        assert np.isin(ticks, [plain.tick_low, plain.tick_high]).all()


def test_driver_opens_configures_and_moves(emu):
    with Driver(FAST, emu.path) as drv:
        drv.configure()
        drv.enable_torque()
        assert all(emu.register(i, "torque_limit") == 511 for i in range(1, 7))
        assert emu.register(2, "moving_speed") == speed_units(5.0, "MX-64")
        assert emu.torque() == dict.fromkeys(range(1, 7), 1)
        assert np.allclose(drv.read_positions(), drv.ticks.quantize(FAST.reset_pose))
        goal = np.asarray(FAST.reset_pose) + [0.1, 0.05, -0.05, 0.05, 0.2, -0.002]
        sent = drv.write_goal(goal)
        drv.read_ticks()  # a round trip: the bus has handled the sync write before it
        assert [emu.register(i, "goal_position") for i in range(1, 7)] == list(sent)
        time.sleep(0.15)
        one_tick = drv.ticks.resolution  # the AX-12A's compliance margin is a 1-tick deadband
        assert np.all(np.abs(drv.read_positions() - drv.ticks.quantize(goal)) <= one_tick + 1e-9)
        health = drv.read_health()
        assert health["joint_1"] == {"temperature": 35, "load": 0, "voltage": 12.0}
    eventually(lambda: emu.torque() == dict.fromkeys(range(1, 7), 0))  # leaving: torque off


def test_wrong_model_is_named(emu):
    emu.set_register(3, "model_number", 29)
    with pytest.raises(DriverError, match=r"ID 3 \(joint_3\) is model 29 \(MX-28\).*MX-64"):
        Driver(FAST, emu.path).open()


def test_missing_id_is_named(emu):
    emu.inject(4, "missing")
    with pytest.raises(CommError, match=r"servo ID\(s\) 4 \(joint_4\) do not answer"):
        Driver(FAST, emu.path).open()


def test_silent_bus_names_port_and_what_to_check():
    emu = Emulator()  # a pty nobody answers on
    try:
        with pytest.raises(CommError) as info:
            Driver(FAST, emu.path).open()
        assert emu.path in str(info.value) and "12 V power" in str(info.value)
    finally:
        emu.stop()


def test_absent_port_names_port():
    port = f"/dev/ttyNOPE{os.getpid()}"  # its own lock file: two suites at once do not collide
    with pytest.raises(DriverError, match=f"{port}.*dialout"):
        Driver(FAST, port).open()


def test_bounded_retries_then_comm_error(emu):
    with Driver(FAST, emu.path) as drv:
        emu.inject(2, "timeout", count=1)  # one lost reply: the retry absorbs it
        drv.read_positions()
        emu.inject(2, "checksum", count=1)
        drv.read_positions()
        emu.inject(2, "timeout")
        sent = emu.servos[2].packets
        start = time.monotonic()
        with pytest.raises(CommError, match=r"servo 2 \(joint_2\).*after 2 tries"):
            drv.read_positions()
        assert emu.servos[2].packets - sent == FAST.retries + 1  # bounded: one try and 1 retry
        # each try ends at its packet timeout (load slack, not a limit on the host's speed)
        assert time.monotonic() - start < (FAST.retries + 1) * FAST.packet_timeout + 5.0


def test_alarm_bits_raise(emu):
    with Driver(FAST, emu.path) as drv:
        emu.inject(5, "overload", count=1)
        with pytest.raises(ServoAlarm, match=r"servo 5 \(joint_5\) reports overload"):
            drv.read_positions()
        emu.set_register(6, "present_temperature", 75)
        with pytest.raises(ServoAlarm, match="75 °C"):
            drv.read_health()


def test_torque_off_reaches_servos_even_with_one_silent(emu):
    drv = Driver(FAST, emu.path)
    drv.open()
    drv.enable_torque()
    emu.inject(3, "timeout")
    drv.torque_off()
    eventually(lambda: emu.torque() == dict.fromkeys(range(1, 7), 0))
    drv.port.closePort()


def test_servo_models_match_spec():
    assert {m: widowx.SERVO_MODELS[m].model_number for m in widowx.SERVO_MODELS} == {
        "AX-12A": 12,
        "MX-28": 29,
        "MX-64": 310,
    }


@pytest.mark.parametrize("kind", ["short", "stale", "garbled", "checksum", "timeout"])
def test_bad_replies_are_retried_and_never_leak_an_sdk_exception(emu, kind):
    """A short or stale reply makes the SDK index past its end (IndexError inside ``ping`` and
    ``readTxRx``); the driver counts it as a failed try: one is absorbed, for ever is a
    CommError that names the servo, at the ping as during reads."""
    with Driver(FAST, emu.path) as drv:
        for _ in range(3):
            emu.inject(2, kind, count=1)
            assert np.allclose(drv.read_positions(), drv.ticks.quantize(FAST.reset_pose))
            emu.inject(5, kind, count=1)
            drv.read_health()
        emu.inject(3, kind)
        with pytest.raises(CommError, match=r"servo 3 \(joint_3\) failed to read present_pos"):
            drv.read_positions()
    for fault in ("short", "stale", "garbled"):  # the model-number read inside the SDK's ping
        with Emulator.for_config(FAST, transport="socket") as fresh:
            fresh.inject(1, fault, count=1)
            Driver(FAST, fresh.path).open().close()  # absorbed by the retry
            fresh.inject(1, fault)
            with pytest.raises(CommError, match=r"servo ID\(s\) 1 \(joint_1\) do not answer"):
                Driver(FAST, fresh.path).open()


def _servo(model, position=2048, goal=2148, speed_units=100):
    from hardware.emulator import Servo

    servo = Servo(1, model, position)
    servo.set(30, goal, 2)
    servo.set(32, speed_units, 2)
    servo.table[24] = 1
    return servo


def test_servo_model_mx_p_control_under_the_speed_cap():
    """MX-28 defaults (P gain 32): at the moving-speed cap far from the goal, then a
    proportional approach; a higher P gain closes the last ticks faster."""
    servo = _servo("MX-28")
    cap = servo.max_speed()  # 100 units x 0.114 rpm = 1.19 rad/s = 777 ticks/s
    servo.advance(servo.updated + 0.05)
    assert servo.position - 2048 == pytest.approx(cap * 0.05)  # speed-limited
    servo.advance(servo.updated + 1.0)
    assert servo.get(36, 2) == 2148 and not servo.table[46]  # there, in whole ticks
    soft, stiff = _servo("MX-28", goal=2053), _servo("MX-28", goal=2053)
    stiff.table[28] = 128
    for s in (soft, stiff):
        s.advance(s.updated + 0.01)
    assert 2048 < soft.position < stiff.position < 2053


def test_servo_model_ax_deadband_and_return_delay():
    """AX-12A defaults: a 1-tick compliance margin is a deadband; 250 -> 500 µs reply delay."""
    near = _servo("AX-12A", position=512, goal=513)
    near.advance(near.updated + 1.0)
    assert near.position == 512  # inside the margin: it does not move
    far = _servo("AX-12A", position=512, goal=532)
    far.advance(far.updated + 2.0)
    assert far.position == pytest.approx(531, abs=1e-6)  # stops at the margin's edge
    back = _servo("AX-12A", position=532, goal=512)
    back.advance(back.updated + 2.0)
    assert back.position == pytest.approx(513, abs=1e-6)
    assert near.reply_delay() == pytest.approx(500e-6)


def test_the_read_back_survives_a_packet_cut_short_by_a_signal(emu):
    """A signal between the write lock's acquire and its ``try`` (or inside the SDK) leaves
    the lock held and the SDK's busy flag set; the shutdown's read-back must still get
    torque off through and confirm it on all six servos. (Seen once in 100 kill runs: a
    SIGUSR2 2.7 ms into the torque-on writes, every read-back then failed.)"""
    drv = Driver(FAST, emu.path).open()
    drv.enable_torque()
    drv.port.write_lock.acquire()
    drv.port.is_using = True
    state = drv.close()
    assert state.verified and state.describe() == "torque is off (read back on 6/6 servos)"
    assert emu.torque() == dict.fromkeys(range(1, 7), 0)


def test_a_device_port_is_locked_and_opened_exclusively():
    """On a device path (the emulator's pty) the port is ``flock``ed as well as the lock
    file, which names the holder's pid; both go with the holder."""
    import fcntl
    import os

    from hardware.driver import PortLock

    emu = Emulator()
    try:
        drv = Driver(FAST, emu.path)
        drv.acquire()
        assert PortLock(emu.path).holder() == os.getpid()
        fd = os.open(emu.path, os.O_RDWR | os.O_NOCTTY)
        try:
            with pytest.raises(BlockingIOError):
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            drv.release()
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # free once released
        finally:
            os.close(fd)
        assert PortLock(emu.path).holder() is None
    finally:
        emu.stop()


def test_a_packet_sent_late_counts_as_sent_and_a_full_line_as_a_short_write():
    """pyserial's timed write raised once its timeout had run out even when the whole packet
    had gone out (a writer descheduled on a loaded PC), so the retry put the goal on the bus
    twice; a port that takes nothing for ``bound`` seconds gives a short count instead (the
    SDK's COMM_TX_FAIL), within about that bound."""
    from hardware.driver import _Port

    with socket.create_server(("127.0.0.1", 0)) as server:
        url = f"socket://127.0.0.1:{server.getsockname()[1]}"
        port = _Port(url, latency_ms=1.0, bound=1e-9)  # over before the write returns
        assert port.openPort()
        peer, _ = server.accept()
        try:
            data = bytes(range(1, 13))
            assert port.writePort(data) == len(data)
            got, deadline = b"", time.monotonic() + 10
            while len(got) < len(data) and time.monotonic() < deadline:
                if select.select([peer], [], [], 0.05)[0]:
                    got += peer.recv(64)
            assert got == data
            assert not select.select([peer], [], [], 0.05)[0]  # once
            port.bound = 0.2
            flood = b"\xff" * (64 << 20)  # more than both socket buffers hold
            t0 = time.monotonic()
            sent = port.writePort(flood)
            assert 0 < sent < len(flood) and time.monotonic() - t0 < 5.0
        finally:
            peer.close()
            port.closePort()


@pytest.mark.parametrize(
    "burst, babbling",
    [(b"\xff" * 300, True), (bytes(range(1, 15)), False)],
    ids=["300 bytes of 0xFF", "a garbled reply"],
)
def test_bytes_beyond_any_status_packet_are_a_babbling_line_whichever_timeout_ends_them(
    burst, babbling
):
    """A line that babbles in bursts (or whose babble a loaded host reads with a gap) lets the
    SDK's own packet timeout fire before the transaction bound, as a corrupt reply: more bytes
    than the longest status packet make it the babbling line all the same. A garbled reply of
    a status packet's length stays a corrupt reply, which the retries handle. The packet
    timeout is 0.5 s, so a peer descheduled on a loaded machine still answers inside it."""
    import threading

    import dynamixel_sdk as sdk

    from hardware.driver import BusWatchdog, _Port

    with socket.create_server(("127.0.0.1", 0)) as server:
        port = _Port(f"socket://127.0.0.1:{server.getsockname()[1]}", latency_ms=250.0, bound=60.0)
        assert port.openPort()
        peer, _ = server.accept()

        def answer():
            if select.select([peer], [], [], 30)[0] and peer.recv(64):
                peer.sendall(burst)  # then silence

        replier = threading.Thread(target=answer, daemon=True)
        replier.start()
        try:
            t0 = time.monotonic()
            if babbling:
                with pytest.raises(BusWatchdog, match="line sent 300 bytes .a babbling line"):
                    sdk.PacketHandler(1.0).read1ByteTxRx(port, 1, 24)
            else:
                _, result, _ = sdk.PacketHandler(1.0).read1ByteTxRx(port, 1, 24)
                assert result == sdk.COMM_RX_CORRUPT
            assert time.monotonic() - t0 < 30.0  # the packet timeout ended it, not the bound
        finally:
            replier.join(5)
            peer.close()
            port.closePort()
