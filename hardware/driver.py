"""Dynamixel protocol 1.0 driver for the WidowX MKII on dynamixel-sdk.

``Driver`` opens the bus, pings every configured ID and checks its model number, sets the
torque limit and a moving-speed cap, enables torque, sync-writes goal positions in one packet
and reads present positions (and temperature/load/voltage when asked). Every packet is retried
a bounded number of times; what still fails raises ``CommError``, a servo's alarm bits raise
``ServoAlarm``. No dynamixel-sdk exception leaves the driver: the SDK indexes status packets
without checking their length (a short, stale or garbled reply raises ``IndexError`` inside
its ``ping``/``readTxRx``, or passes the checksum off as data), so pings and reads go through
``Driver._transact``, which checks each status packet's LENGTH, and every SDK call counts an
exception as a corrupt reply and retries. ``torque_off`` never
raises: it is the broadcast every failure path starts with, and while the port is open it is
also registered with ``atexit``. ``verify_torque_off`` then reads torque enable back from
every servo, reopening the port while some cannot be reached (a dropped link, a re-plugged
adapter), until all read 0 or ``bus.shutdown_timeout`` has passed; its ``TorqueState`` says
what is known, never more.

Wall-clock bounds, independent of the SDK's own timing: every packet and its reply take at
most ``RobotConfig.transaction_timeout`` (``_Port`` raises ``BusWatchdog`` from inside the
SDK's receive loop, which never times out on its own while bytes keep arriving, and writes
time out likewise). A receive that ends after more bytes than any status packet holds is a
babbling line (``BusWatchdog``) whichever timeout ended it.

One process per port: ``PortLock`` holds an advisory lock file naming its pid, and a device
port is opened with an exclusive ``flock``; a second runner, or ``stop`` without ``--force``,
is refused with ``PortBusy`` naming the holder.

dynamixel-sdk 4.1's ``GroupBulkRead`` cannot run on protocol 1.0 (it passes an argument the
protocol 1 handler does not take) and ``GroupSyncRead`` is protocol 2 only, so positions are
read one servo at a time.
"""

from __future__ import annotations

import atexit
import fcntl
import os
import re
import select
import socket
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import dynamixel_sdk as sdk
import numpy as np
import serial  # pyserial, dynamixel-sdk's own dependency

from hardware import widowx
from hardware.config import RobotConfig, speed_units
from hardware.ticks import TickMap

ADDR = {name: address for name, (address, _) in widowx.CONTROL_TABLE.items()}
STATE_BYTES = 8
"""present_position .. present_temperature: one read gives a servo's position and health."""
ALARM_BITS = {
    sdk.ERRBIT_VOLTAGE: "input voltage",
    sdk.ERRBIT_ANGLE: "angle limit",
    sdk.ERRBIT_OVERHEAT: "overheating",
    sdk.ERRBIT_RANGE: "value out of range",
    sdk.ERRBIT_OVERLOAD: "overload",
    sdk.ERRBIT_INSTRUCTION: "instruction error",
}
"""Status-packet error bits that stop the arm; the checksum bit is retried instead."""


class DriverError(RuntimeError):
    """The bus or a servo cannot be used; the message says what to check."""


class CommError(DriverError):
    """A packet still failed after the configured retries."""


class ServoAlarm(DriverError):
    """A servo reported an alarm bit or runs hotter than allowed."""


class BusWatchdog(CommError):
    """A packet and its reply took longer than the transaction bound (a babbling line)."""


class PortBusy(DriverError):
    """Another process holds the port; ``pid`` is the holder's (None if unknown)."""

    def __init__(self, message: str, pid: int | None):
        super().__init__(message)
        self.pid = pid


SYNC_WRITE = sdk.BROADCAST_ID
"""Key of ``Driver.failed`` under which failed tries of the goal sync write count."""
BABBLE_BYTES = sdk.protocol1_packet_handler.RXPACKET_MAX_LEN
"""Bytes in one transaction beyond which a failed receive is a babbling line: more than the
longest status packet protocol 1 allows, so no late, short or garbled reply reaches it."""
REOPEN_PAUSE = 0.1
"""s: pause before the n-th reopen of the port during a shutdown is n times this."""


@dataclass(frozen=True)
class TorqueState:
    """Torque enable as read back from each servo after a torque off: {id: 0 | 1 | None}
    (None: no valid answer). ``sent_on``: this run had sent torque on."""

    state: dict
    sent_on: bool = True

    @property
    def verified(self) -> bool:
        return all(v == 0 for v in self.state.values())

    @property
    def on(self) -> list[int]:
        return sorted(i for i, v in self.state.items() if v == 1)

    @property
    def unreached(self) -> list[int]:
        return sorted(i for i, v in self.state.items() if v is None)

    @property
    def safe(self) -> bool:
        """Nothing left on that this run knows of: every servo read 0, or the run never sent
        torque on and no servo reads 1."""
        return self.verified or (not self.sent_on and not self.on)

    def describe(self) -> str:
        n = len(self.state)
        if self.verified:
            return f"torque is off (read back on {n}/{n} servos)"
        if self.safe:
            return (
                f"torque was never turned on by this run (read back off on "
                f"{n - len(self.unreached)}/{n} servos, no answer from servos "
                f"{_ids(self.unreached)})"
            )
        what = []
        if self.on:
            what.append(f"servos {_ids(self.on)} still report torque on")
        if self.unreached:
            what.append(f"could not reach servos {_ids(self.unreached)}")
        return (
            f"TORQUE MAY BE ON: {'; '.join(what)} — switch off the 12 V supply or run "
            "`mjx-reach-robot stop`"
        )


def _ids(ids) -> str:
    return ", ".join(map(str, ids))


def lock_path(port: str) -> Path:
    """The advisory lock file of a port (a device's real path, so aliases share it)."""
    name = port if "://" in port else os.path.realpath(port)
    return (
        Path(tempfile.gettempdir()) / f"mjx-reach-robot.{re.sub(r'[^A-Za-z0-9.-]', '_', name)}.lock"
    )


class PortLock:
    """An advisory ``flock`` on the port's lock file, holding this process's pid.

    The kernel drops the lock when the holder ends, ``kill -9`` included, so a stale file
    never blocks a later run.
    """

    def __init__(self, port: str):
        self.port = port
        self.path = lock_path(port)
        self.fd: int | None = None

    def acquire(self) -> None:
        if self.fd is not None:
            return
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            pid = _read_pid(fd)
            os.close(fd)
            raise PortBusy(
                f"{self.port} is in use by another mjx-reach-robot (pid {pid}, lock file "
                f"{self.path}): let that run end (it turns torque off itself) or stop it; "
                "`mjx-reach-robot stop --force` broadcasts torque off anyway",
                pid,
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing drops the flock
            self.fd = None

    def holder(self) -> int | None:
        """The pid holding the port, or None when it is free (checked, not taken)."""
        if self.fd is not None:
            return os.getpid()
        try:
            fd = os.open(self.path, os.O_RDONLY)
        except OSError:
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return _read_pid(fd) or -1
        finally:
            os.close(fd)
        return None


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode().strip()
        return int(text) if text.isdigit() else None
    except OSError:
        return None


class _Port(sdk.PortHandler):
    """PortHandler with our latency in the packet timeout, a monotonic clock, a read that
    sleeps in select, a wall-clock bound on every transaction and an exclusive open.

    The stock ``readPort`` polls a non-blocking port in a busy loop; waiting in ``select``
    frees the CPU (and the GIL, for an in-process emulator) while a status packet is on its way.
    The SDK's receive loop checks its timeout only while too few bytes have arrived, so a line
    sending a stream of 0xFF keeps it looping for ever: ``readPort`` raises ``BusWatchdog``
    once the transaction has run ``bound`` seconds. A stream with gaps (noise in bursts, or
    a host descheduled while the line kept talking) lets the SDK time out first, as a corrupt
    reply; once more bytes than any status packet holds arrived, that timeout is the same
    babbling line and raises ``BusWatchdog`` too, whichever clock ran out first. Writes share
    that bound and one lock, so the step watchdog's torque-off broadcast from its own thread
    never interleaves bytes with a packet of the control loop. A write returns the bytes the
    OS took: pyserial's timed write raises when its timeout has run out even after the whole
    packet went out (a thread descheduled on a loaded PC), and the retry then put that packet
    on the bus twice.
    """

    def __init__(self, name: str, latency_ms: float, bound: float, exclusive: bool = True):
        super().__init__(name)
        self.latency_ms = latency_ms
        self.bound = bound
        self.exclusive = exclusive
        self.hard_deadline = float("inf")
        self.received = 0  # bytes read since the current packet went out
        self.write_lock = threading.Lock()

    def setupPort(self, cflag_baud):  # noqa: N802 - SDK's name
        """The SDK's, plus pyserial URLs (``socket://HOST:PORT``: a serial-over-TCP server,
        the emulator's socket transport); a device path goes the SDK's way, then gets an
        exclusive ``flock`` (``PortBusy`` when another process holds one)."""
        if self.is_open:
            self.closePort()
        if "://" not in self.port_name:
            super().setupPort(cflag_baud)
            if self.exclusive:
                try:
                    fcntl.flock(self.ser.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    self.closePort()
                    raise PortBusy(
                        f"{self.port_name} is opened exclusively by another process: close "
                        "it (another runner, a serial terminal) first",
                        None,
                    ) from None
        else:
            self.ser = serial.serial_for_url(self.port_name, baudrate=self.baudrate, timeout=0)
            sock = getattr(self.ser, "_socket", None)  # pyserial's socket:// keeps Nagle on,
            if sock is not None:  # which holds a read request back behind a sync write
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.is_open = True  # a new connection holds nothing stale
            self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        os.set_blocking(self.ser.fileno(), False)  # writes wait in select, never in the OS
        return True

    def closePort(self):  # noqa: N802 - SDK's name
        """Close without raising (the device may be gone)."""
        try:
            self.ser.close()
        except Exception:  # noqa: BLE001 - a vanished device or a reset socket
            pass
        self.is_open = False

    def reset(self) -> None:
        """Forget a packet a signal cut short: the SDK's busy flag and the write lock (a
        signal landing between the lock's acquire and its ``try`` leaves it held). Only for
        a caller that knows no other thread writes (the shutdown, after the step watchdog
        has stopped)."""
        self.is_using = False
        self.write_lock = threading.Lock()

    def writePort(self, packet):  # noqa: N802 - SDK's name
        if not self.write_lock.acquire(timeout=self.bound):
            raise BusWatchdog(f"the port stayed busy for {self.bound * 1e3:.0f} ms")
        try:
            return self._write_within_bound(bytes(packet))
        finally:
            self.write_lock.release()

    def _write_within_bound(self, data: bytes) -> int:
        """Bytes of ``data`` the port took before ``bound`` seconds passed with it not ready
        (a short count is the SDK's ``COMM_TX_FAIL``); time spent after a write is not held
        against bytes already sent."""
        fd = self.ser.fileno()
        deadline = time.monotonic() + self.bound
        sent = 0
        while sent < len(data):
            _, ready, _ = select.select([], [fd], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                break
            try:
                sent += os.write(fd, data[sent:])
            except (BlockingIOError, InterruptedError):
                continue
        return sent

    def getCurrentTime(self):  # noqa: N802 - SDK's name
        """Milliseconds on the monotonic clock: the SDK's ``time.time()`` jumps when the wall
        clock is stepped (NTP, a VM resuming), which times a packet out at once."""
        return time.monotonic() * 1000.0

    def setPacketTimeout(self, packet_length):  # noqa: N802 - SDK's name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + 2.0 * self.latency_ms + 2.0
        self._start_transaction()

    def setPacketTimeoutMillis(self, msec):  # noqa: N802 - SDK's name
        super().setPacketTimeoutMillis(msec)
        self._start_transaction()

    def _start_transaction(self) -> None:
        self.hard_deadline = time.monotonic() + self.bound
        self.received = 0

    def _babbling(self) -> BusWatchdog:
        self.hard_deadline = float("inf")
        took = self.getTimeSinceStart()
        return BusWatchdog(
            f"no valid status packet in {took:.0f} ms while the line sent {self.received} "
            "bytes (a babbling line: another device, noise or a wrong baud rate)"
        )

    def isPacketTimeout(self):  # noqa: N802 - SDK's name
        timed_out = super().isPacketTimeout()
        if timed_out and self.received > BABBLE_BYTES:
            raise self._babbling()
        return timed_out

    def readPort(self, length):  # noqa: N802 - SDK's name
        if time.monotonic() > self.hard_deadline:
            raise self._babbling()
        if not self.ser.in_waiting:
            select.select([self.ser.fileno()], [], [], 0.0005)
        data = self.ser.read(length)
        self.received += len(data)
        return data


class Driver:
    """The WidowX servo bus. Use as a context manager: leaving it turns torque off."""

    def __init__(self, config: RobotConfig, port: str | None = None, exclusive: bool = True):
        """``exclusive=False`` (``stop --force``): no lock file, no exclusive open."""
        self.config = config
        self.ticks = TickMap(config)
        self.port_name = port or config.port
        self.port = _Port(
            self.port_name, config.latency_timer_ms, config.transaction_timeout, exclusive
        )
        self.lock = PortLock(self.port_name) if exclusive else None
        self.torque_sent = False  # torque on was sent (some servo may have it on)
        self.torque_state: TorqueState | None = None  # the last read-back
        self.ph = sdk.PacketHandler(1.0)
        self.sync = sdk.GroupSyncWrite(self.port, self.ph, ADDR["goal_position"], 2)
        for dxl_id in self.ticks.ids:
            self.sync.addParam(dxl_id, [0, 0])
        self.torque_enabled = False
        self.last_goal: np.ndarray | None = None
        self.health: dict = {}
        self.tries = 0  # packet tries sent, retries included ...
        self.failed = Counter()  # ... and those that failed, per servo ID or SYNC_WRITE

    def __enter__(self) -> Driver:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> Driver:
        """Take the port (lock file, exclusive open) and check every servo answers with its
        configured model; on failure torque goes off and the port is released."""
        self.acquire()
        try:
            self.ping_all()
        except BaseException:
            self.close()  # broadcast off, read back what answers, release the port and lock
            raise
        return self

    def acquire(self) -> None:
        """Take the lock file and open the port; ``PortBusy`` if another process holds it,
        ``DriverError`` if it cannot be opened. Nothing is sent."""
        if self.lock is not None:
            self.lock.acquire()
        try:
            self._open_port()
        except PortBusy:
            self.release()
            raise

    def _open_port(self) -> None:
        try:
            self.port.setBaudRate(self.config.baud)
        except PortBusy:
            raise
        except Exception as exc:  # pyserial raises SerialException / OSError
            raise DriverError(
                f"cannot open serial port {self.port_name}: {exc}. Check the USB adapter is "
                f"plugged in, the path (--port or bus.port) and that you may use it "
                f"(member of the 'dialout' group)"
            ) from exc
        atexit.register(self.torque_off)  # interpreter exit with the port still open

    def _reopen(self) -> bool:
        """Close and open the port again (a dropped link, a re-plugged adapter)."""
        self.port.closePort()
        try:
            self._open_port()
        except DriverError:
            return False
        return True

    def release(self) -> None:
        """Close the port and drop the lock file, sending nothing."""
        self.port.closePort()
        atexit.unregister(self.torque_off)
        if self.lock is not None:
            self.lock.release()

    def close(self) -> TorqueState:
        """Torque off, read back (``verify_torque_off``), then release the port and lock."""
        try:
            if self.port.is_open or self.torque_sent:
                self.torque_state = self.verify_torque_off()
            elif self.torque_state is None:  # the port never opened: nothing was sent
                self.torque_state = TorqueState(dict.fromkeys(self.ticks.ids), sent_on=False)
            return self.torque_state
        finally:
            self.release()

    def verify_torque_off(self, timeout: float | None = None) -> TorqueState:
        """Broadcast torque off and read torque enable back from every servo until all read
        0, reopening the port while some cannot be reached; no other thread may write to
        the port meanwhile (the step watchdog is stopped first). Ends within ``timeout`` s
        (default ``bus.shutdown_timeout``) plus one transaction bound plus the time to open
        the port; a servo not read by then counts as unreached.

        A run that never sent torque on gets one pass (it only reports what it finds).
        Never raises.
        """
        budget = self.config.shutdown_timeout if timeout is None else timeout
        deadline = time.monotonic() + budget
        self.port.reset()  # a signal may have cut the last packet short
        state = dict.fromkeys(self.ticks.ids)
        attempt = 0
        while True:
            if attempt and any(v is None for v in state.values()):
                self._reopen()
            if self.port.is_open:
                self.torque_off()
                for s in self.ticks.servos:
                    if state[s.id] == 0:
                        continue
                    if self.torque_sent and time.monotonic() >= deadline:
                        break
                    state[s.id], line_down = self._read_torque(s)
                    if line_down:  # the port or the line failed, not this servo: reopen
                        break
                    if state[s.id] == 1:  # missed the broadcast: tell it alone
                        self._quiet(
                            lambda s=s: self.ph.write1ByteTxOnly(
                                self.port, s.id, ADDR["torque_enable"], 0
                            )
                        )
            attempt += 1
            left = deadline - time.monotonic()
            if all(v == 0 for v in state.values()) or left <= 0 or not self.torque_sent:
                return TorqueState(state, self.torque_sent)
            time.sleep(min(REOPEN_PAUSE * attempt, left))

    def _read_torque(self, s) -> tuple[int | None, bool]:
        """One read of torque enable (the attempts of ``verify_torque_off`` are its retries):
        (value or None, whether the port or line itself failed). An alarm bit does not hide
        the answer."""
        self._flush_input()
        try:
            data, result, error = self._transact(s.id, sdk.INST_READ, [ADDR["torque_enable"], 1], 1)
        except (BusWatchdog, OSError, serial.SerialException):
            self.port.is_using = False
            return None, True
        except Exception:  # noqa: BLE001 - the SDK indexed a garbled reply
            self.port.is_using = False
            return None, False
        if result != sdk.COMM_SUCCESS or error & sdk.ERRBIT_CHECKSUM or data[0] > 1:
            return None, False
        return data[0], False

    def _quiet(self, call) -> bool:
        try:
            ok = call() == sdk.COMM_SUCCESS
        except Exception:  # noqa: BLE001 - the port may be gone
            ok = False
        self.port.is_using = False
        return ok

    def stop_all(self) -> TorqueState:
        """Open the port, broadcast torque off and read back every servo's torque enable.

        ``mjx-reach-robot stop`` calls this from another shell when a runner is stuck or was
        killed with -9: the broadcast needs no answering servo. Raises ``PortBusy`` while a
        run holds the port (unless built with ``exclusive=False``); a port that cannot be
        opened is retried until ``bus.shutdown_timeout`` like a lost one.
        """
        if self.lock is not None:
            self.lock.acquire()
        self.torque_sent = True  # someone else's torque: verify as if ours
        try:
            try:
                self._open_port()
            except PortBusy:
                raise
            except DriverError:
                pass  # verify_torque_off reopens until its deadline
            return self.verify_torque_off()
        finally:
            self.release()

    def ping_all(self) -> None:
        """Ping every configured ID; raise naming the IDs that are missing or of another model."""
        missing, wrong = [], []
        for s in self.ticks.servos:
            model = widowx.SERVO_MODELS[s.model]
            number = self._retry(lambda s=s: self._ping(s), s, "ping", False)
            if number is None:
                missing.append(f"{s.id} ({s.dof})")
            elif number != model.model_number:
                names = {m.model_number: m.name for m in widowx.SERVO_MODELS.values()}
                wrong.append(
                    f"ID {s.id} ({s.dof}) is model {number} ({names.get(number, '?')}), "
                    f"config says {s.model} ({model.model_number})"
                )
        if len(missing) == len(self.ticks.servos):
            raise CommError(
                f"no servo answers on {self.port_name} at {self.config.baud} baud: check the "
                f"arm's 12 V power, the cable to the USB adapter, bus.baud and the port "
                f"(--port or bus.port)"
            )
        if missing:
            raise CommError(
                f"servo ID(s) {', '.join(missing)} do not answer on "
                f"{self.port_name}: check their cables and IDs (servos[].id)"
            )
        if wrong:
            raise DriverError("; ".join(wrong) + ": fix servos[].model in the robot config")

    def configure(self) -> None:
        """Write the torque limit and the moving-speed cap to every servo (torque stays off)."""
        for s in self.ticks.servos:
            self._write2(s, "torque_limit", self.config.torque_limit)
            self._write2(s, "moving_speed", speed_units(self.config.moving_speed, s.model))

    def enable_torque(self) -> None:
        self.torque_sent = True
        for s in self.ticks.servos:
            self._write1(s, "torque_enable", 1)
        self.torque_enabled = True

    def torque_off(self) -> bool:
        """Broadcast torque off (twice, in case a byte is lost); never raises. Returns
        whether a broadcast went out (not whether it arrived: ``verify_torque_off`` reads
        that back).

        A broadcast needs no status packet, so a silent servo costs no timeout and the call
        returns in well under a millisecond.
        """
        self.port.is_using = False  # a signal may have interrupted a packet mid-way
        sent = False
        for _ in range(2):
            sent |= self._quiet(
                lambda: self.ph.write1ByteTxOnly(
                    self.port, sdk.BROADCAST_ID, ADDR["torque_enable"], 0
                )
            )
        self.torque_enabled = False
        return sent

    def write_goal(self, q: np.ndarray) -> np.ndarray:
        """Sync-write goal positions for joint values ``q`` (6); returns the ticks sent."""
        ticks = self.ticks.to_ticks(q)
        for dxl_id, t in zip(self.ticks.ids, ticks, strict=True):
            self.sync.changeParam(dxl_id, [sdk.DXL_LOBYTE(int(t)), sdk.DXL_HIBYTE(int(t))])
        for _ in range(self.config.retries + 1):
            self.tries += 1
            try:
                result = self.sync.txPacket()
                why = self.ph.getTxRxResult(result)
            except Exception as exc:  # noqa: BLE001 - an SDK or port error is a failed try
                self.port.is_using = False
                result = sdk.COMM_TX_FAIL
                why = f"{type(exc).__name__}: {exc}"  # EPIPE of a dropped link lands here
            if result == sdk.COMM_SUCCESS:
                self.last_goal = ticks
                return ticks
            self.failed[SYNC_WRITE] += 1
        raise CommError(f"sync write of goal positions failed on {self.port_name}: {why}")

    def read_ticks(self) -> np.ndarray:
        """Present positions of the six DoFs in ticks, with their health (``self.health``).

        One read per servo covers position, speed, load, voltage and temperature (addresses
        36..43), so temperature is checked every step at no extra packet; alarm bits come
        with every status packet. A servo at or above ``control.max_temperature`` raises.
        """
        out = np.empty(len(self.ticks.servos), dtype=int)
        health = {}
        for j, s in enumerate(self.ticks.servos):
            data = self._read(s, "present_position", STATE_BYTES)
            out[j] = data[0] | (data[1] << 8)
            raw_load = data[4] | (data[5] << 8)
            load = -(raw_load & 0x3FF) if raw_load & 0x400 else raw_load & 0x3FF
            health[s.dof] = {"temperature": data[7], "load": load, "voltage": data[6] / 10.0}
            if data[7] >= self.config.max_temperature:
                raise ServoAlarm(
                    f"servo {s.id} ({s.dof}) is at {data[7]} °C, at or above "
                    f"control.max_temperature = {self.config.max_temperature} °C: let it "
                    "cool, check for a jam"
                )
        self.health = health
        return out

    def read_positions(self) -> np.ndarray:
        """Present joint values (rad, gripper in m), ACTUATED order."""
        return self.ticks.from_ticks(self.read_ticks())

    def read_health(self) -> dict:
        """Temperature (°C), load (signed, of 1023) and voltage (V) per DoF; raise if too hot."""
        self.read_ticks()
        return self.health

    def _read(self, s, name: str, length: int) -> list[int]:
        address = ADDR[name]
        return self._retry(
            lambda: self._transact(s.id, sdk.INST_READ, [address, length], length),
            s,
            f"read {name}",
        )

    def _ping(self, s) -> tuple[int | None, int, int]:
        """PING, then read the model number: (model number, result, error)."""
        _, result, error = self._transact(s.id, sdk.INST_PING, [], 0)
        if result != sdk.COMM_SUCCESS:
            return None, result, error
        data, result, error = self._transact(s.id, sdk.INST_READ, [ADDR["model_number"], 2], 2)
        return (data[0] | data[1] << 8 if result == sdk.COMM_SUCCESS else None), result, error

    def _transact(self, dxl_id: int, instruction: int, params: list[int], answer: int):
        """One instruction and its status packet: (data, result, error), checked for length.

        The SDK's ``readTxRx`` slices ``answer`` bytes off the packet without checking its
        LENGTH field, so a short or stale status packet hands back the checksum (or nothing)
        as data; here such a packet is a corrupt reply.
        """
        tx = [0xFF, 0xFF, dxl_id, len(params) + 2, instruction, *params, 0]
        rx, result, error = self.ph.txRxPacket(self.port, tx)
        if result != sdk.COMM_SUCCESS:
            return [], result, 0
        if len(rx) != answer + 6 or rx[3] != answer + 2:
            return [], sdk.COMM_RX_CORRUPT, 0
        return list(rx[5 : 5 + answer]), result, error

    def _write1(self, s, name: str, value: int) -> None:
        def call():
            return None, *self.ph.write1ByteTxRx(self.port, s.id, ADDR[name], value)

        self._retry(call, s, f"write {name}")

    def _write2(self, s, name: str, value: int) -> None:
        def call():
            return None, *self.ph.write2ByteTxRx(self.port, s.id, ADDR[name], value)

        self._retry(call, s, f"write {name}")

    def _flush_input(self) -> None:
        """Drop what is waiting; bounded, so a line that keeps sending cannot hold it (a
        socket's ``reset_input_buffer`` reads until nothing is left)."""
        try:
            if "://" not in self.port_name:
                self.port.ser.reset_input_buffer()
                return
            for _ in range(16):
                if not self.port.ser.in_waiting:
                    return
                self.port.ser.read(4096)
        except Exception:  # noqa: BLE001 - the port is gone: the call that follows says so
            pass

    def _retry(self, call, s, what: str, required: bool = True):
        """Run ``call() -> (data, result, error)`` up to retries+1 times.

        Returns the data; raises ServoAlarm on an alarm bit and CommError when every try
        failed (or returns None when ``required`` is false).
        """
        result = sdk.COMM_RX_CORRUPT
        failure = None
        for _ in range(self.config.retries + 1):
            # Drop what is waiting (a late reply to an earlier packet, a garbled one), except
            # after a timeout: then a late reply to this same packet is a valid answer.
            if result != sdk.COMM_RX_TIMEOUT:
                self._flush_input()
            self.tries += 1
            try:
                data, result, error = call()
            except Exception as exc:  # noqa: BLE001 - a short or garbled reply, a gone port
                self.port.is_using = False
                result = sdk.COMM_RX_CORRUPT
                failure = exc
                self.failed[s.id] += 1
                continue
            if result != sdk.COMM_SUCCESS:
                self.failed[s.id] += 1
                continue
            alarms = [text for bit, text in ALARM_BITS.items() if error & bit]
            if alarms:
                raise ServoAlarm(
                    f"servo {s.id} ({s.dof}) reports {', '.join(alarms)} (error byte {error:#04x}) "
                    f"during {what}: check the arm for a jam, overload or supply voltage"
                )
            if error & sdk.ERRBIT_CHECKSUM:
                result = sdk.COMM_RX_CORRUPT
                self.failed[s.id] += 1
                continue
            return data
        if not required:
            return None
        tries = self.config.retries + 1
        why = self.ph.getTxRxResult(result)
        if failure is not None and not isinstance(failure, IndexError | ValueError):
            why = f"{type(failure).__name__}: {failure}."  # the port, not the packet
        raise CommError(
            f"servo {s.id} ({s.dof}) failed to {what} after {tries} tries on {self.port_name}: "
            f"{why} Check the cable and power of servo {s.id}."
        )
