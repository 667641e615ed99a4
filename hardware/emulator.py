"""A Dynamixel protocol 1.0 servo bus on a pseudo terminal, for tests and dry runs.

``Emulator(servos)`` opens a pty and answers, from one background thread, the packets the
real dynamixel-sdk sends to its slave path: PING, READ, WRITE (also broadcast) and SYNC WRITE.
Each servo keeps a protocol 1.0 control table with the e-Manual's defaults and a servo model:
with torque on, its position follows the goal through a proportional loop (MX: P gain 32;
AX-12A: compliance margin 1 tick as a deadband, slope 32) capped at the moving speed, is
reported in whole ticks, and every status packet waits the return delay (250 -> 500 µs).
Every instruction it receives is recorded (bounded), so tests can inspect exactly what
reached the bus. ``inject`` adds faults: lost replies, corrupt checksums, short replies (half
the data, valid checksum), stale replies (an empty status packet, as a write's
acknowledgement looks), garbled replies (random bytes), over-temperature, overload alarms,
missing IDs, stuck servos and late replies (``latency``), on every packet or one in ``every``.
Faults of the line itself: ``babble`` (a stream of 0xFF bytes, the line jammed: nothing
the host sends gets through), and on the socket transport ``drop`` (every client is cut off,
as by a pulled USB cable; with ``down_for`` new connections are refused that long, as while
the adapter re-enumerates) and any number of clients at once (a second program on the bus).

The thread wakes at least every 50 ms, so ``stop()`` returns within a bounded time.
"""

from __future__ import annotations

import math
import os
import random
import select
import socket
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass

import dynamixel_sdk as sdk

from hardware import widowx

TABLE_SIZE = 74
TRANSPORTS = ("pty", "socket")
FAULTS = (
    "timeout",
    "checksum",
    "short",
    "stale",
    "garbled",
    "overheat",
    "overload",
    "missing",
    "stuck",
    "latency",
)
TEMPERATURE_LIMIT = 80  # °C where a real MX/AX raises its overheating bit
RETURN_DELAY = 250  # control-table default (address 5): the reply waits 2 µs x this
MX_P_GAIN = 32  # MX protocol 1.0 default P gain (address 28; D, I at 26, 27 are 0)
AX_MARGIN, AX_SLOPE = 1, 32  # AX-12A defaults: compliance margins (26, 27), slopes (28, 29)
MX_TAU = 0.0125  # s: position-loop time constant at P = 32 (scales as 32 / P); a modelling
AX_TAU = 0.025  # s: at slope 32 (scales as slope / 32); choice, the e-Manual gives no figure


def checksum(body) -> int:
    """Protocol 1.0 checksum of ID, LENGTH, INSTRUCTION/ERROR and parameters."""
    return ~sum(body) & 0xFF


def packet(dxl_id: int, code: int, params=()) -> bytes:
    """A protocol 1.0 packet: FF FF ID LEN code params CHK (instruction or status)."""
    body = [dxl_id, len(params) + 2, code, *params]
    return bytes([0xFF, 0xFF, *body, checksum(body)])


@dataclass(frozen=True)
class Received:
    """One instruction packet as the bus saw it."""

    time: float  # time.monotonic()
    id: int
    instruction: int
    params: bytes


@dataclass
class Fault:
    kind: str
    after: int  # packets addressed to the servo before the fault starts
    count: int | None  # faulty replies, None for ever
    started: float | None = None
    every: int = 1  # acts on one packet in this many
    delay: float = 0.0  # s a ``latency`` fault holds the reply back


class Servo:
    """One emulated servo: its control table and its motion toward the goal."""

    def __init__(self, dxl_id: int, model: str, position: int):
        self.model = widowx.SERVO_MODELS[model]
        self.table = bytearray(TABLE_SIZE)
        self.set(0, self.model.model_number, 2)
        self.table[2], self.table[3], self.table[4] = 36, dxl_id, 1  # firmware, ID, 1 Mbaud
        self.set(8, self.model.ticks - 1, 2)  # CCW angle limit
        self.table[11], self.table[16] = TEMPERATURE_LIMIT, 2  # status return level: all
        self.set(14, 1023, 2)
        self.set(34, 1023, 2)
        self.table[42], self.table[43] = 120, 35  # 12.0 V, 35 °C
        self.table[5] = RETURN_DELAY
        if self.model.name == "AX-12A":
            self.table[26], self.table[27], self.table[28], self.table[29] = (
                AX_MARGIN,
                AX_MARGIN,
                AX_SLOPE,
                AX_SLOPE,
            )
        else:
            self.table[28] = MX_P_GAIN
        self.position = float(position)
        self.set(30, position, 2)
        self.set(36, position, 2)
        self.packets = 0
        self.faults: list[Fault] = []
        self.updated = time.monotonic()

    def get(self, address: int, size: int) -> int:
        return int.from_bytes(self.table[address : address + size], "little")

    def set(self, address: int, value: int, size: int) -> None:
        self.table[address : address + size] = int(value).to_bytes(size, "little")

    def max_speed(self) -> float:
        """Ticks per second at the present moving-speed setting (0 = the model's top speed)."""
        units = self.get(32, 2) & 0x3FF
        rpm_unit = 0.111 if self.model.name == "AX-12A" else 0.114
        rad_s = units * rpm_unit * 2 * 3.141592653589793 / 60 if units else self.model.no_load_speed
        return rad_s / self.model.rad_per_tick

    def loop(self, error: float) -> tuple[float, float]:
        """(deadband in ticks, time constant in s) of the position loop for ``error``.

        MX: P control, no deadband, faster with a higher P gain (address 28). AX-12A: the
        compliance margin of the error's direction is a deadband (26 CW, 27 CCW), the slope
        (28 CW, 29 CCW) softens the loop."""
        if self.model.name == "AX-12A":
            cw = error < 0
            margin, slope = self.table[26 if cw else 27], self.table[28 if cw else 29]
            return float(margin), AX_TAU * max(slope, 1) / AX_SLOPE
        return 0.0, MX_TAU * MX_P_GAIN / max(self.table[28], 1)

    def advance(self, now: float) -> None:
        """Move for the time since the last update: proportional toward the goal, at most at
        the moving speed, nothing inside the deadband; present position in whole ticks."""
        dt, self.updated = now - self.updated, now
        goal = self.get(30, 2)
        moving = False
        stuck = any(f.kind == "stuck" and self.packets > f.after for f in self.faults)
        error = goal - self.position
        margin, tau = self.loop(error)
        if self.table[24] and not stuck and abs(error) > margin:
            gap, cap = abs(error) - margin, self.max_speed()
            capped = max(0.0, (gap - cap * tau) / cap)  # time spent at the speed limit
            if dt <= capped:
                gap -= cap * dt
            else:
                gap = min(gap, cap * tau) * math.exp(-(dt - capped) / tau)
            self.position = goal - math.copysign(margin + gap, error)
            moving = gap > 0.5
        self.set(36, round(self.position), 2)
        self.table[46] = int(moving)

    def reply_delay(self) -> float:
        """Seconds between an instruction and its status packet (return delay time)."""
        return 2e-6 * self.table[5]

    def active(self, kind: str, now: float) -> Fault | None:
        """The fault of ``kind`` that acts on the current packet, if any (counts its use)."""
        for f in self.faults:
            if f.kind != kind or self.packets <= f.after or f.count == 0:
                continue
            if (self.packets - f.after - 1) % f.every:
                continue
            if f.started is None:
                f.started = now
            if f.count is not None:
                f.count -= 1
            return f
        return None


class Emulator:
    """The servo bus on a pty. ``start()``/``stop()`` or use it as a context manager."""

    def __init__(
        self, servos=widowx.SERVOS, positions=None, record: int = 200_000, transport: str = "pty"
    ):
        """``servos``: objects with ``id`` and ``model``; ``positions``: start ticks per ID.

        ``transport``: ``"pty"`` (``path`` is a device like ``/dev/pts/3``) or ``"socket"``
        (``path`` is ``socket://127.0.0.1:PORT``, any number of clients). A pty hands every
        write to a kernel worker thread, which a loaded machine delays by hundreds of ms
        (measured here: >400 ms at load 12 on 2 cores, the emulator thread idle in select);
        loopback TCP delivers in the writer's own system call, so tests use the socket.
        """
        if transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {TRANSPORTS}, not {transport!r}")
        positions = positions or {}
        self.servos = {
            s.id: Servo(s.id, s.model, positions.get(s.id, widowx.SERVO_MODELS[s.model].center))
            for s in servos
        }
        self.received: deque[Received] = deque(maxlen=record)
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.transport = transport
        self._buffers: dict = {}  # client socket (None: the pty) -> bytes not yet a packet
        self._drop = threading.Event()
        self._dropped = threading.Event()
        self._down_until = 0.0
        self._babble_until = 0.0
        self.connections = 0  # clients accepted so far (socket transport)
        if transport == "pty":
            self.master, self.slave = os.openpty()
            tty.setraw(self.slave)
            self.path = os.ttyname(self.slave)
        else:
            self._listener = socket.create_server(("127.0.0.1", 0))
            self.path = f"socket://127.0.0.1:{self._listener.getsockname()[1]}"

    @classmethod
    def for_config(cls, config, at: str = "reset", transport: str = "pty") -> Emulator:
        """The servos of a RobotConfig, at the reset pose or (``at="center"``) centre ticks."""
        from hardware.ticks import TickMap  # the emulator itself knows only ticks

        if at not in ("reset", "center"):
            raise ValueError(f"at must be 'reset' or 'center', not {at!r}")
        positions = {}
        if at == "reset":
            tm = TickMap(config)
            positions = dict(zip(tm.ids, map(int, tm.to_ticks(config.reset_pose)), strict=True))
        return cls(config.servos, positions, transport=transport)

    def __enter__(self) -> Emulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> Emulator:
        self._thread = threading.Thread(target=self._serve, name="dxl-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        if self.transport == "socket":
            for sock in (*self._buffers, self._listener):
                sock.close()
            self._buffers.clear()
            return
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self.master = self.slave = -1

    def inject(
        self,
        dxl_id: int,
        kind: str,
        after: int = 0,
        count: int | None = None,
        every: int = 1,
        delay: float = 0.0,
    ) -> Fault:
        """Make servo ``dxl_id`` misbehave once it has seen ``after`` more packets, on one
        packet in ``every`` from then on, ``count`` times (None: for ever).

        ``timeout``: no reply; ``checksum``: reply with a wrong checksum; ``short``, ``stale``,
        ``garbled``: half the data, no data, random bytes (see the module doc); ``overheat``:
        temperature 85 °C and the overheating bit; ``overload``: the overload bit;
        ``missing``: the ID is gone from the bus (like ``timeout`` for ever); ``stuck``: it
        answers but no longer moves (a jam, a blocked joint); ``latency``: the reply comes
        ``delay`` s late.
        """
        if kind not in FAULTS:
            raise ValueError(f"unknown fault {kind!r}; choose one of {FAULTS}")
        if every < 1:
            raise ValueError(f"every must be >= 1, not {every}")
        with self.lock:
            servo = self.servos[dxl_id]
            count = None if kind == "missing" else count
            fault = Fault(kind, servo.packets + after, count, every=every, delay=delay)
            servo.faults.append(fault)
        return fault

    def drop(self, down_for: float = 0.0, timeout: float = 2.0) -> None:
        """Cut every client off (socket transport): their next read sees the link closed and
        their writes fail (EPIPE). For ``down_for`` s (``math.inf``: for good) a new client is
        cut off as soon as it connects; after that the bus takes clients again."""
        if self.transport != "socket":
            raise ValueError("drop needs the socket transport")
        self._down_until = time.monotonic() + down_for
        self._dropped.clear()
        self._drop.set()
        if self._thread is not None and self._thread.is_alive():
            self._dropped.wait(timeout)

    def babble(self, seconds: float = math.inf) -> None:
        """Jam the line for ``seconds``: a stream of 0xFF bytes to every client, and nothing
        the clients send reaches a servo meanwhile."""
        self._babble_until = time.monotonic() + seconds

    def quiet(self) -> None:
        """End a ``babble``."""
        self._babble_until = 0.0

    @property
    def clients(self) -> int:
        """Clients connected now (socket transport; the pty counts as one)."""
        return len(self._buffers) if self.transport == "socket" else 1

    def set_register(self, dxl_id: int, name: str, value: int) -> None:
        """Set a control-table entry by its ``widowx.CONTROL_TABLE`` name (e.g. temperature)."""
        address, size = widowx.CONTROL_TABLE[name]
        with self.lock:
            servo = self.servos[dxl_id]
            servo.set(address, value, size)
            if name == "present_position":
                servo.position = float(value)

    def register(self, dxl_id: int, name: str) -> int:
        address, size = widowx.CONTROL_TABLE[name]
        with self.lock:
            servo = self.servos[dxl_id]
            servo.advance(time.monotonic())
            return servo.get(address, size)

    def goal_writes(self) -> list[tuple[float, dict[int, int]]]:
        """Every goal position that reached the bus: (time, {id: ticks}) per packet."""
        address = widowx.CONTROL_TABLE["goal_position"][0]
        out = []
        for r in list(self.received):
            if r.instruction == sdk.INST_SYNC_WRITE and r.params[0] == address:
                n = r.params[1]
                body = r.params[2:]
                goals = {
                    body[i]: int.from_bytes(body[i + 1 : i + 1 + n][:2], "little")
                    for i in range(0, len(body), n + 1)
                }
                out.append((r.time, goals))
            elif r.instruction == sdk.INST_WRITE and r.params[0] == address:
                out.append((r.time, {r.id: int.from_bytes(r.params[1:3], "little")}))
        return out

    def torque_off_times(self) -> list[float]:
        """Times of the packets that wrote torque enable = 0 (broadcast or to one ID)."""
        address = widowx.CONTROL_TABLE["torque_enable"][0]
        off = bytes([address, 0])
        return [
            r.time
            for r in list(self.received)
            if r.instruction == sdk.INST_WRITE and r.params[:2] == off
        ]

    def torque(self) -> dict[int, int]:
        with self.lock:
            return {i: s.table[24] for i, s in self.servos.items()}

    # --- the bus thread -------------------------------------------------------------------

    def _receive(self, wait: float) -> list[tuple[object, bytes]]:
        """(client, bytes) received within ``wait`` s; the pty is the client None."""
        if self.transport == "pty":
            ready, _, _ = select.select([self.master], [], [], wait)
            return [(None, os.read(self.master, 4096))] if ready else []
        if self._drop.is_set():
            for conn in self._buffers:
                conn.close()
            self._buffers.clear()
            self._drop.clear()
            self._dropped.set()
        ready, _, _ = select.select([self._listener, *self._buffers], [], [], wait)
        out = []
        for sock in ready:
            if sock is self._listener:
                conn, _ = self._listener.accept()
                if time.monotonic() < self._down_until:  # the adapter is still gone
                    conn.close()
                    continue
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self._buffers[conn] = bytearray()
                self.connections += 1
                continue
            try:
                data = sock.recv(4096)
            except OSError:
                data = b""
            if not data:  # the client closed
                sock.close()
                del self._buffers[sock]
                continue
            out.append((sock, data))
        return out

    def _send(self, data: bytes, client) -> None:
        if self.transport == "pty":
            os.write(self.master, data)
        elif client in self._buffers:
            client.sendall(data)

    def _babble(self) -> None:
        """Send 0xFF bytes to every client that can take them now."""
        targets = [self.master] if self.transport == "pty" else list(self._buffers)
        _, writable, _ = select.select([], targets, [], 0)
        for target in writable:
            try:
                if self.transport == "pty":
                    os.write(target, b"\xff" * 256)
                else:
                    target.send(b"\xff" * 256)
            except OSError:
                pass

    def _serve(self) -> None:
        while not self._stop.is_set():
            babbling = time.monotonic() < self._babble_until
            try:
                received = self._receive(0.001 if babbling else 0.05)
            except (OSError, ValueError):  # the bus went away
                return
            for client, data in received:
                if babbling:
                    continue  # the jammed line garbles whatever the host sends
                buf = self._buffers.setdefault(client, bytearray())
                buf += data
                while True:
                    pkt = self._take_packet(buf)
                    if pkt is None:
                        break
                    self._handle(pkt, client)
            if babbling:
                self._babble()

    @staticmethod
    def _take_packet(buf: bytearray) -> bytes | None:
        """Cut the next complete packet (FF FF ID LEN ...) off ``buf``; drop leading noise."""
        while len(buf) >= 4:
            if buf[0] != 0xFF or buf[1] != 0xFF or buf[2] == 0xFF:
                del buf[0]
                continue
            length = buf[3]
            if length < 2:
                del buf[0]
                continue
            if len(buf) < length + 4:
                return None
            pkt = bytes(buf[: length + 4])
            del buf[: length + 4]
            return pkt
        return None

    def _handle(self, pkt: bytes, client=None) -> None:
        now = time.monotonic()
        dxl_id, inst, params = pkt[2], pkt[4], pkt[5:-1]
        good = checksum(pkt[2:-1]) == pkt[-1]
        self.received.append(Received(now, dxl_id, inst, params))
        with self.lock:
            for servo in self.servos.values():
                servo.advance(now)
            if dxl_id == sdk.BROADCAST_ID:
                if good:
                    self._broadcast(inst, params)
                return
            servo = self.servos.get(dxl_id)
            if servo is None:
                return
            servo.packets += 1
            if servo.active("missing", now) or servo.active("timeout", now):
                return
            error = 0 if good else sdk.ERRBIT_CHECKSUM
            if servo.active("overheat", now):
                servo.table[43] = 85
            if servo.table[43] >= servo.table[11]:
                error |= sdk.ERRBIT_OVERHEAT
            if servo.active("overload", now):
                error |= sdk.ERRBIT_OVERLOAD
            data = self._execute(servo, inst, params) if good else b""
            if data is None:
                error |= sdk.ERRBIT_INSTRUCTION
                data = b""
            delay = servo.reply_delay()
            late = servo.active("latency", now)
            if late:
                delay += late.delay
            reply = bytearray(packet(dxl_id, error, data))
            if servo.active("checksum", now):
                reply[-1] ^= 0xFF
            elif servo.active("short", now):
                reply = packet(dxl_id, error, data[: len(data) // 2])
            elif servo.active("stale", now):
                reply = packet(dxl_id, error)
            elif servo.active("garbled", now):
                reply = random.Random(dxl_id * 7919 + servo.packets).randbytes(len(reply))
        time.sleep(delay)  # the servo's return delay: bus latency of every status packet
        try:
            self._send(reply, client)
        except OSError:
            pass

    @staticmethod
    def _execute(servo: Servo, inst: int, params: bytes) -> bytes | None:
        """Apply one instruction to one servo; the status parameters, None if unknown."""
        if inst == sdk.INST_PING:
            return b""
        if inst == sdk.INST_READ and len(params) == 2:
            address, size = params
            return bytes(servo.table[address : address + size])
        if inst == sdk.INST_WRITE and len(params) >= 2:
            address = params[0]
            servo.table[address : address + len(params) - 1] = params[1:]
            return b""
        return None

    def _broadcast(self, inst: int, params: bytes) -> None:
        if inst == sdk.INST_WRITE and len(params) >= 2:
            for servo in self.servos.values():
                self._execute(servo, inst, params)
        elif inst == sdk.INST_SYNC_WRITE and len(params) >= 2:
            address, n = params[0], params[1]
            body = params[2:]
            for i in range(0, len(body) - n, n + 1):
                servo = self.servos.get(body[i])
                if servo is not None and not servo.active("missing", time.monotonic()):
                    servo.table[address : address + n] = body[i + 1 : i + 1 + n]
