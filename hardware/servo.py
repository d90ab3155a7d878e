"""The servo bus: four Dynamixel servos through the official SDK (Protocol 2.0 for the XL-320,
1.0 for the AX-12A). Every call checks both the communication result and the servo's error byte.

Angles are converted to raw units here, per servo profile (the SDK's "easy" layer declares the
wrong range for the XL-320): raw = centre + sign * (angle + offset) / degrees_per_unit.

The bus logs to the `hardware.servo` logger: opening and closing the port and torque-off at INFO, a
status packet asked for again and every failed transaction at WARNING, and each transaction (servo,
instruction, register, value, result) at DEBUG, so a session's bus traffic can be read afterwards
(`chelonia -vv ...` or `--log-file`).
"""
from __future__ import annotations

import logging
import math
import termios
import threading
import time
from dataclasses import dataclass

import numpy as np

from hardware.profiles import ServoProfile

DEFAULT_IDS = (1, 2, 3, 4)  # servo IDs in joint order
BROADCAST_ID = 0xFE  # every servo on the bus; a broadcast WRITE gets no status packet (ROBOTIS e-Manual)
ADAPTER_LATENCY_MS = 16.0  # the USB adapter's latency timer: 16 ms, the U2D2's (FTDI) default
RETRIES = 2  # a lost or corrupted status packet is asked for again this many times before it is a fault
SETTLE_S = 1.0  # a bus just opened (adapter just plugged in, servos just powered) may miss packets this long
# the rates a scan tries by default, per protocol (ROBOTIS e-Manual: XL-320 baud register 0-3; AX-12A common rates)
SCAN_BAUDS = {2.0: (9600, 57600, 115200, 1_000_000),
              1.0: (9600, 19200, 57600, 115200, 200_000, 250_000, 400_000, 500_000, 1_000_000)}

log = logging.getLogger(__name__)


class BusError(RuntimeError):
    """The bus did not deliver a packet (no reply, corrupt reply, port trouble)."""


class ServoFault(RuntimeError):
    """A servo answered with an error: overheating, overload, voltage, access, range."""


@dataclass(frozen=True)
class ServoState:
    id: int
    position: int
    load: int
    voltage_v: float
    temperature_c: int
    hardware_error: int


@dataclass(frozen=True)
class JointMap:
    """How joint angles (rad, the simulator's conventions) map to raw servo units."""

    profile: ServoProfile
    ids: tuple[int, ...] = DEFAULT_IDS
    signs: tuple[int, ...] = (1, -1, 1, -1)  # the right side is mounted mirrored
    offsets_rad: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)  # calibration: joint angle at the servo's centre

    def to_raw(self, q: np.ndarray) -> np.ndarray:
        """q (..., 4) rad -> raw positions (..., 4), rounded and kept inside the servo's range."""
        deg = np.degrees(np.asarray(q, dtype=float) + np.asarray(self.offsets_rad))
        raw = self.profile.center_unit + np.asarray(self.signs) * deg / self.profile.degrees_per_unit
        return np.clip(np.rint(raw), 0, self.profile.position_units - 1).astype(int)

    def to_rad(self, raw: np.ndarray) -> np.ndarray:
        deg = (np.asarray(raw, dtype=float) - self.profile.center_unit) * self.profile.degrees_per_unit
        return np.radians(deg * np.asarray(self.signs)) - np.asarray(self.offsets_rad)

    def raw_limits(self, limits_rad: np.ndarray) -> np.ndarray:
        """(4, 2) raw (low, high) of each joint's angle limits."""
        lo = self.to_raw(np.asarray(limits_rad)[:, 0])
        hi = self.to_raw(np.asarray(limits_rad)[:, 1])
        return np.stack([np.minimum(lo, hi), np.maximum(lo, hi)], axis=1)


class ServoBus:
    def __init__(self, port: str, profile: ServoProfile, ids: tuple[int, ...] = DEFAULT_IDS, baud: int = 1_000_000,
                 latency_ms: float = ADAPTER_LATENCY_MS):
        if profile.protocol is None or profile.control is None:
            raise ValueError(f"servo profile {profile.name}: a PWM servo has no bus; use a Dynamixel profile")
        self.port_name = port
        self.profile = profile
        self.table = profile.control
        self.ids = tuple(ids)
        self.baud = baud
        self.latency_ms = latency_ms
        self.port = None
        self.packet = None
        self.errors = 0  # consecutive failed transactions
        self.alerts: set[int] = set()  # servos that flagged a hardware error
        self.lock = threading.RLock()  # one transaction at a time (the watchdog's thread also talks)

    # connection -------------------------------------------------------------------------------------
    def connect(self) -> "ServoBus":
        """Open the port at the bus's baud rate and lock it for this process (flock, as pyserial's
        `exclusive` does), so no second program drives the same servos; BusError saying what to do."""
        import serial
        from dynamixel_sdk import PacketHandler, PortHandler

        port = PortHandler(self.port_name)
        latency = self.latency_ms

        def await_status(packet_length: int) -> None:  # dynamixel-sdk's rule with this adapter's latency
            port.packet_start_time = port.getCurrentTime()
            port.packet_timeout = port.tx_time_per_byte * packet_length + 2.0 * latency + 2.0

        port.setPacketTimeout = await_status
        try:
            opened = port.openPort() and port.setBaudRate(self.baud)
        except (serial.SerialException, OSError, termios.error) as e:  # e.g. /dev/null is no serial port
            raise BusError(self._open_problem(e)) from None
        if not opened:
            port.closePort()
            raise BusError(f"port {self.port_name}: cannot open at {self.baud} baud")
        try:
            port.ser.exclusive = True
        except (serial.SerialException, OSError):
            port.closePort()
            raise BusError(f"port {self.port_name} is in use by another process (another chelonia run?); "
                           f"stop it or choose another port") from None
        self.port = port
        self.packet = PacketHandler(self.profile.protocol)
        log.info("bus %s open at %d baud: %s, protocol %g, servo ids %s", self.port_name, self.baud,
                 self.profile.name, self.profile.protocol, ",".join(map(str, self.ids)))
        return self

    def _open_problem(self, e: Exception) -> str:
        import errno

        from serial.tools import list_ports

        code = getattr(e, "errno", None)
        if code == errno.ENOENT:
            ports = ", ".join(sorted(p.device for p in list_ports.comports())) or "none found"
            return (f"port {self.port_name}: no such device; is the USB adapter (U2D2 or similar) plugged in? "
                    f"serial ports here: {ports}")
        if code == errno.EACCES:
            return (f"port {self.port_name}: permission denied; add yourself to the dialout group "
                    f"(sudo usermod -aG dialout $USER, then log in again)")
        return f"port {self.port_name}: cannot open ({e})"

    def close(self) -> None:
        if self.port is not None:
            self.port.closePort()
            self.port = None
            log.info("bus %s closed", self.port_name)

    def __enter__(self) -> "ServoBus":
        return self if self.port is not None else self.connect()

    def __exit__(self, *exc) -> None:
        self.close()

    # checked transactions -------------------------------------------------------------------------
    def _check(self, servo_id: int, what: str, result: int, error: int) -> None:
        from dynamixel_sdk import COMM_SUCCESS

        if result != COMM_SUCCESS:
            self.errors += 1
            log.warning("servo %d: %s: %s (%d failed in a row)", servo_id, what, self.packet.getTxRxResult(result),
                        self.errors)
            raise BusError(f"servo {servo_id}: {what}: {self.packet.getTxRxResult(result)}")
        self.errors = 0
        if self.profile.protocol == 2.0 and error & 0x80:
            self.alerts.add(servo_id)  # hardware error status is set; read it with state()
            error &= 0x7F
        if error:
            log.warning("servo %d: %s: error byte %#04x", servo_id, what, error)
            raise ServoFault(f"servo {servo_id}: {what}: {self.packet.getRxPacketError(error)} (error byte {error:#04x})")

    def _asked(self, transaction, *args) -> tuple:
        """One instruction and its status packet, asked again (RETRIES times at most) when the status
        packet is lost or corrupted: each instruction here sets or reads a register, so asking twice is
        asking once. A fault that persists reaches _check."""
        from dynamixel_sdk import COMM_RX_CORRUPT, COMM_RX_TIMEOUT

        for attempt in range(RETRIES + 1):
            with self.lock:
                out = transaction(self.port, *args)
            if out[-2] not in (COMM_RX_TIMEOUT, COMM_RX_CORRUPT):
                break
            if attempt < RETRIES:
                log.warning("servo %s: %s: status packet %s, asking again (%d of %d)", args[0], transaction.__name__,
                            "lost" if out[-2] == COMM_RX_TIMEOUT else "corrupt", attempt + 1, RETRIES)
        return out

    def ping(self, servo_id: int) -> int:
        """The servo's model number."""
        model, result, error = self._asked(self.packet.ping, servo_id)
        log.debug("servo %d: ping -> model %s (result %d, error %#04x)", servo_id, model, result, error)
        self._check(servo_id, "ping", result, error)
        return model

    def first_ping(self, servo_id: int, settle_s: float = SETTLE_S) -> int:
        """The servo's model number, asked on a freshly connected bus: a ping whose answer is lost (no
        reply, a corrupt one, a port still busy) is asked again — as a lost status packet is — for up to
        `settle_s`, the port's input cleared in between; the last BusError if it never answers. A servo
        fault (an answer with an error byte) is not retried."""
        deadline = time.monotonic() + settle_s
        while True:
            try:
                return self.ping(servo_id)
            except BusError:
                if time.monotonic() >= deadline:
                    raise
            with self.lock:
                self.port.is_using = False
                self.port.clearPort()
            time.sleep(0.02)

    def answering(self, ids: tuple[int, ...]) -> dict[int, int]:
        """{id: model} of the servos among `ids` that answer a ping now (one ask each; Protocol 2.0: one
        broadcast ping for all of them)."""
        from dynamixel_sdk import COMM_SUCCESS

        if self.profile.protocol == 2.0:
            with self.lock:
                found, result = self.packet.broadcastPing(self.port)
            if result == COMM_SUCCESS or found:
                return {i: int(v[0]) for i, v in sorted(found.items()) if i in ids}
            return {}
        out = {}
        for i in ids:
            with self.lock:
                model, result, error = self.packet.ping(self.port, i)
            if result == COMM_SUCCESS:
                out[i] = int(model)
        return out

    def read(self, servo_id: int, addr: int, size: int) -> int:
        fn = {1: self.packet.read1ByteTxRx, 2: self.packet.read2ByteTxRx, 4: self.packet.read4ByteTxRx}[size]
        value, result, error = self._asked(fn, servo_id, addr)
        log.debug("servo %d: read %d (%d bytes) -> %s (result %d, error %#04x)", servo_id, addr, size, value, result,
                  error)
        self._check(servo_id, f"read {addr}", result, error)
        return value

    def write(self, servo_id: int, addr: int, value: int, size: int) -> None:
        fn = {1: self.packet.write1ByteTxRx, 2: self.packet.write2ByteTxRx, 4: self.packet.write4ByteTxRx}[size]
        result, error = self._asked(fn, servo_id, addr, int(value))
        log.debug("servo %d: write %d (%d bytes) <- %d (result %d, error %#04x)", servo_id, addr, size, int(value),
                  result, error)
        self._check(servo_id, f"write {addr}", result, error)

    # the robot's needs ----------------------------------------------------------------------------
    def models(self) -> dict[int, int]:
        return {i: self.ping(i) for i in self.ids}

    def torque(self, on: bool) -> None:
        for i in self.ids:
            self.write(i, self.table.torque_enable, int(on), 1)

    def torque_off_quietly(self) -> None:
        """Best effort, for shutdown paths — also from a signal handler that interrupted a transaction,
        and from the watchdog's thread while the control loop hangs inside one: one broadcast packet
        turns every servo off at once, then each servo is told again; errors are swallowed."""
        if self.port is None:
            return
        log.info("bus %s: torque off, every servo", self.port_name)
        held = self.lock.acquire(timeout=0.2)  # a hung transaction does not keep the torque on
        try:
            self.port.is_using = False  # an interrupted transaction would leave the SDK's port busy for good
            try:
                self.packet.write1ByteTxOnly(self.port, BROADCAST_ID, self.table.torque_enable, 0)
            except Exception:  # the port itself may be gone (adapter unplugged)
                pass
            for i in self.ids:  # unchecked, and past the lock: this must not wait for anyone
                try:
                    self.port.is_using = False
                    self.packet.write1ByteTxRx(self.port, i, self.table.torque_enable, 0)
                except Exception:
                    pass
        finally:
            if held:
                self.lock.release()

    def write_limits(self, raw_limits: np.ndarray) -> None:
        """Joint limits into EEPROM (CW/CCW angle limits); torque goes off first, as EEPROM requires."""
        self.torque(False)
        for i, (lo, hi) in zip(self.ids, np.asarray(raw_limits, dtype=int)):
            self.write(i, self.table.cw_limit, int(lo), 2)
            self.write(i, self.table.ccw_limit, int(hi), 2)

    def read_limits(self) -> dict[int, tuple[int, int]]:
        return {i: (self.read(i, self.table.cw_limit, 2), self.read(i, self.table.ccw_limit, 2)) for i in self.ids}

    def sync_goal(self, raw: np.ndarray) -> None:
        """All goal positions in one SYNC_WRITE packet."""
        from dynamixel_sdk import COMM_SUCCESS, DXL_HIBYTE, DXL_LOBYTE, GroupSyncWrite

        group = GroupSyncWrite(self.port, self.packet, self.table.goal_position, 2)
        for i, value in zip(self.ids, np.asarray(raw, dtype=int)):
            value = int(value)
            if not group.addParam(i, [DXL_LOBYTE(value), DXL_HIBYTE(value)]):
                raise BusError(f"servo {i}: sync write: cannot add goal {value}")
        with self.lock:
            result = group.txPacket()
        log.debug("sync write %d: goals %s (result %d)", self.table.goal_position,
                  " ".join(f"{i}={int(v)}" for i, v in zip(self.ids, np.asarray(raw, dtype=int))), result)
        if result != COMM_SUCCESS:
            self.errors += 1
            log.warning("sync write: %s (%d failed in a row)", self.packet.getTxRxResult(result), self.errors)
            raise BusError(f"sync write: {self.packet.getTxRxResult(result)}")
        self.errors = 0

    def state(self, servo_id: int) -> ServoState:
        t = self.table
        hw = self.read(servo_id, t.hardware_error, 1) if t.hardware_error is not None else 0
        return ServoState(servo_id, self.read(servo_id, t.present_position, 2), self.read(servo_id, t.present_load, 2),
                          self.read(servo_id, t.present_voltage, 1) / 10.0, self.read(servo_id, t.present_temperature, 1),
                          hw)

    def states(self) -> list[ServoState]:
        return [self.state(i) for i in self.ids]

    def positions(self) -> np.ndarray:
        return np.array([self.read(i, self.table.present_position, 2) for i in self.ids])


def ramp(start: np.ndarray, goal: np.ndarray, max_step: float) -> np.ndarray:
    """Waypoints from start to goal (..., 4) with no joint moving more than max_step per waypoint."""
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    n = max(1, int(math.ceil(np.max(np.abs(goal - start)) / max_step)))
    f = np.arange(1, n + 1)[:, None] / n
    return start[None] + f * (goal - start)[None]


def scan(port: str, profile: ServoProfile, bauds: tuple[int, ...] | None = None, ids: tuple[int, ...] = tuple(range(253)),
         latency_ms: float = ADAPTER_LATENCY_MS) -> dict[int, dict[int, int]]:
    """{baud: {id: model}}: which servos answer on `port` at each baud rate (the profile's protocol;
    by default the rates of SCAN_BAUDS). BusError when the port cannot be opened."""
    out: dict[int, dict[int, int]] = {}
    for baud in bauds or SCAN_BAUDS[profile.protocol or 2.0]:
        with ServoBus(port, profile, ids=(), baud=baud, latency_ms=latency_ms) as bus:
            out[baud] = bus.answering(ids)
    return out
