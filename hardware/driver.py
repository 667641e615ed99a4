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
raises: it is the one call every failure path ends with, and while the port is open it is
also registered with ``atexit``.

dynamixel-sdk 4.1's ``GroupBulkRead`` cannot run on protocol 1.0 (it passes an argument the
protocol 1 handler does not take) and ``GroupSyncRead`` is protocol 2 only, so positions are
read one servo at a time.
"""

from __future__ import annotations

import atexit
import select
import socket
import time

import dynamixel_sdk as sdk
import numpy as np
import serial  # pyserial, dynamixel-sdk's own dependency

from hardware import widowx
from hardware.config import RobotConfig, speed_units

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


class TickMap:
    """rad (m for the gripper) <-> ticks for the six DoFs, in ``widowx.ACTUATED`` order.

    Arm joint: ``tick = centre + offset + sign * q / rad_per_tick``. Gripper: linear from
    ``gripper_opening`` (closed, open) to ``gripper_ticks``. Goal ticks are clipped to the
    ticks that lie inside the joint limits, so rounding never leaves the limits.
    """

    def __init__(self, c: RobotConfig):
        self.order = [widowx.ACTUATED.index(s.dof) for s in c.servos]
        by_dof = {s.dof: s for s in c.servos}
        self.servos = [by_dof[d] for d in widowx.ACTUATED]
        self.ids = [s.id for s in self.servos]
        zero, scale, base = [], [], []
        for s in self.servos:
            model = widowx.SERVO_MODELS[s.model]
            if s.dof == "gripper":
                (closed, opened), (t_closed, t_open) = c.gripper_opening, c.gripper_ticks
                zero.append(t_closed)
                scale.append((opened - closed) / (t_open - t_closed))
                base.append(closed)
            else:
                zero.append(model.center + s.offset)
                scale.append((-1.0 if s.inverted else 1.0) * model.rad_per_tick)
                base.append(0.0)
        self.zero, self.scale, self.base = map(np.asarray, (zero, scale, base))
        self.resolution = np.abs(self.scale)
        ends = self.to_ticks_float(np.asarray([c.target_low, c.target_high]))
        self.tick_low = np.ceil(ends.min(axis=0) - 1e-9).astype(int)
        self.tick_high = np.floor(ends.max(axis=0) + 1e-9).astype(int)

    def to_ticks_float(self, q: np.ndarray) -> np.ndarray:
        return self.zero + (np.asarray(q, dtype=np.float64) - self.base) / self.scale

    def to_ticks(self, q: np.ndarray) -> np.ndarray:
        """Nearest ticks inside the joint limits."""
        ticks = np.rint(self.to_ticks_float(q)).astype(int)
        return np.clip(ticks, self.tick_low, self.tick_high)

    def from_ticks(self, ticks) -> np.ndarray:
        return self.base + (np.asarray(ticks, dtype=np.float64) - self.zero) * self.scale

    def quantize(self, q: np.ndarray) -> np.ndarray:
        """The joint values the servos will actually be sent for ``q``."""
        return self.from_ticks(self.to_ticks(q))


class _Port(sdk.PortHandler):
    """PortHandler with our latency in the packet timeout, a monotonic clock and a read that
    sleeps in select.

    The stock ``readPort`` polls a non-blocking port in a busy loop; waiting in ``select``
    frees the CPU (and the GIL, for an in-process emulator) while a status packet is on its way.
    """

    def __init__(self, name: str, latency_ms: float):
        super().__init__(name)
        self.latency_ms = latency_ms

    def setupPort(self, cflag_baud):  # noqa: N802 - SDK's name
        """The SDK's, plus pyserial URLs (``socket://HOST:PORT``: a serial-over-TCP server,
        the emulator's socket transport); a device path goes the SDK's way."""
        if "://" not in self.port_name:
            return super().setupPort(cflag_baud)
        if self.is_open:
            self.closePort()
        self.ser = serial.serial_for_url(self.port_name, baudrate=self.baudrate, timeout=0)
        sock = getattr(self.ser, "_socket", None)  # pyserial's socket:// keeps Nagle on, which
        if sock is not None:  # holds a read request back behind an unacknowledged sync write
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def getCurrentTime(self):  # noqa: N802 - SDK's name
        """Milliseconds on the monotonic clock: the SDK's ``time.time()`` jumps when the wall
        clock is stepped (NTP, a VM resuming), which times a packet out at once."""
        return time.monotonic() * 1000.0

    def setPacketTimeout(self, packet_length):  # noqa: N802 - SDK's name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + 2.0 * self.latency_ms + 2.0

    def readPort(self, length):  # noqa: N802 - SDK's name
        if not self.ser.in_waiting:
            select.select([self.ser.fileno()], [], [], 0.0005)
        return self.ser.read(length)


class Driver:
    """The WidowX servo bus. Use as a context manager: leaving it turns torque off."""

    def __init__(self, config: RobotConfig, port: str | None = None):
        self.config = config
        self.ticks = TickMap(config)
        self.port_name = port or config.port
        self.port = _Port(self.port_name, config.latency_timer_ms)
        self.ph = sdk.PacketHandler(1.0)
        self.sync = sdk.GroupSyncWrite(self.port, self.ph, ADDR["goal_position"], 2)
        for dxl_id in self.ticks.ids:
            self.sync.addParam(dxl_id, [0, 0])
        self.torque_enabled = False
        self.last_goal: np.ndarray | None = None
        self.health: dict = {}

    def __enter__(self) -> Driver:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        """Open the serial port and check every servo answers with its configured model."""
        self._open_port()
        self.ping_all()

    def _open_port(self) -> None:
        try:
            self.port.setBaudRate(self.config.baud)
        except Exception as exc:  # pyserial raises SerialException / OSError
            raise DriverError(
                f"cannot open serial port {self.port_name}: {exc}. Check the USB adapter is "
                f"plugged in, the path (--port or bus.port) and that you may use it "
                f"(member of the 'dialout' group)"
            ) from exc
        atexit.register(self.torque_off)  # interpreter exit with the port still open

    def close(self) -> None:
        """Torque off, then release the port."""
        if self.port.is_open:
            self.torque_off()
            self.port.closePort()
        atexit.unregister(self.torque_off)

    def stop_all(self) -> dict[int, int | None]:
        """Open the port, broadcast torque off and read back every servo's torque enable.

        ``mjx-reach-robot stop`` calls this from another shell when a runner is stuck or was
        killed with -9: the broadcast needs no answering servo. Returns {id: 0 | 1 | None}
        (None: the servo did not answer the read-back).
        """
        self._open_port()
        try:
            self.torque_off()
            state = {}
            for s in self.ticks.servos:
                try:
                    data = self._retry(
                        lambda s=s: self._transact(
                            s.id, sdk.INST_READ, [ADDR["torque_enable"], 1], 1
                        ),
                        s,
                        "read torque_enable",
                        required=False,
                    )
                except ServoAlarm:  # it answered with an alarm bit: report its state as unknown
                    data = None
                state[s.id] = None if data is None else data[0]
            return state
        finally:
            self.close()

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
        for s in self.ticks.servos:
            self._write1(s, "torque_enable", 1)
        self.torque_enabled = True

    def torque_off(self) -> None:
        """Broadcast torque off (twice, in case a byte is lost); never raises.

        A broadcast needs no status packet, so a silent servo costs no timeout and the call
        returns in well under a millisecond.
        """
        self.port.is_using = False  # a signal may have interrupted a packet mid-way
        for _ in range(2):
            try:
                self.ph.write1ByteTxOnly(self.port, sdk.BROADCAST_ID, ADDR["torque_enable"], 0)
            except Exception:  # the port may be gone: nothing more to do
                pass
            self.port.is_using = False
        self.torque_enabled = False

    def write_goal(self, q: np.ndarray) -> np.ndarray:
        """Sync-write goal positions for joint values ``q`` (6); returns the ticks sent."""
        ticks = self.ticks.to_ticks(q)
        for dxl_id, t in zip(self.ticks.ids, ticks, strict=True):
            self.sync.changeParam(dxl_id, [sdk.DXL_LOBYTE(int(t)), sdk.DXL_HIBYTE(int(t))])
        for _ in range(self.config.retries + 1):
            try:
                result = self.sync.txPacket()
            except Exception:  # noqa: BLE001 - an SDK or port error counts as a failed try
                self.port.is_using = False
                result = sdk.COMM_TX_FAIL
            if result == sdk.COMM_SUCCESS:
                self.last_goal = ticks
                return ticks
        raise CommError(
            f"sync write of goal positions failed on {self.port_name}: "
            f"{self.ph.getTxRxResult(result)}"
        )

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
        try:
            self.port.ser.reset_input_buffer()
        except Exception:  # noqa: BLE001 - the port is gone: the call that follows says so
            pass

    def _retry(self, call, s, what: str, required: bool = True):
        """Run ``call() -> (data, result, error)`` up to retries+1 times.

        Returns the data; raises ServoAlarm on an alarm bit and CommError when every try
        failed (or returns None when ``required`` is false).
        """
        result = sdk.COMM_RX_CORRUPT
        for _ in range(self.config.retries + 1):
            # Drop what is waiting (a late reply to an earlier packet, a garbled one), except
            # after a timeout: then a late reply to this same packet is a valid answer.
            if result != sdk.COMM_RX_TIMEOUT:
                self._flush_input()
            try:
                data, result, error = call()
            except Exception:  # noqa: BLE001 - the SDK indexed a short or garbled reply
                self.port.is_using = False
                result = sdk.COMM_RX_CORRUPT
                continue
            if result != sdk.COMM_SUCCESS:
                continue
            alarms = [text for bit, text in ALARM_BITS.items() if error & bit]
            if alarms:
                raise ServoAlarm(
                    f"servo {s.id} ({s.dof}) reports {', '.join(alarms)} (error byte {error:#04x}) "
                    f"during {what}: check the arm for a jam, overload or supply voltage"
                )
            if error & sdk.ERRBIT_CHECKSUM:
                result = sdk.COMM_RX_CORRUPT
                continue
            return data
        if not required:
            return None
        tries = self.config.retries + 1
        raise CommError(
            f"servo {s.id} ({s.dof}) failed to {what} after {tries} tries on {self.port_name}: "
            f"{self.ph.getTxRxResult(result)} Check the cable and power of servo {s.id}."
        )
