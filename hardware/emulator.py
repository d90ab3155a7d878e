"""A Dynamixel Protocol 2.0 servo emulator on a pseudo-terminal, for tests without the robot.

A thread on the master end of a pty parses instruction packets (PING, READ, WRITE, SYNC_WRITE,
with byte stuffing and CRC-16 checked) and answers status packets with the SDK's own CRC (none to a
broadcast WRITE or SYNC_WRITE, as real servos); the real
SDK opens the slave end through `PortHandler`. Each emulated servo has an XL-320-like control
table, moves toward its goal with a first-order lag while torque is on, refuses EEPROM writes while
torque is on, and can be given faults: no reply, lost replies, CRC errors, overheating, overload. Each servo
listens at its own baud rate (1 Mbps unless set): it answers only while the port is set to that rate, as a
real servo answers nothing at another one.
"""
from __future__ import annotations

import os
import select
import termios
import threading
import time
import tty
from dataclasses import dataclass, field

from hardware.profiles import XL320_TABLE

HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])
PING, READ, WRITE, SYNC_WRITE, STATUS = 0x01, 0x02, 0x03, 0x83, 0x55
BROADCAST = 0xFE
ERR_ACCESS, ERR_CRC, ERR_INSTRUCTION, ERR_DATA_RANGE = 0x07, 0x03, 0x02, 0x04
ALERT = 0x80
HW_OVERLOAD, HW_OVERHEAT, HW_VOLTAGE = 0x01, 0x02, 0x04  # XL-320 hardware error status bits
EEPROM_END = 19  # addresses below are EEPROM: writable only with torque off


_SPEEDS = {getattr(termios, f"B{b}"): b for b in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000,
                                                   576000, 921600, 1000000, 2000000, 3000000, 4000000)
           if hasattr(termios, f"B{b}")}


def crc16(data: bytes) -> int:
    """CRC-16 of Protocol 2.0, computed by the Dynamixel SDK itself."""
    from dynamixel_sdk import Protocol2PacketHandler

    return Protocol2PacketHandler().updateCRC(0, list(data), len(data))


def stuff(payload: bytes) -> bytes:
    """Insert 0xFD after every FF FF FD inside a packet body."""
    out = bytearray()
    for b in payload:
        out.append(b)
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd":
            out.append(0xFD)
    return bytes(out)


def unstuff(payload: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(payload):
        out.append(payload[i])
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd" and i + 1 < len(payload) and payload[i + 1] == 0xFD:
            i += 1
        i += 1
    return bytes(out)


@dataclass
class EmulatedServo:
    id: int
    model: int = 350
    tau_s: float = 0.02  # first-order lag of the motion toward the goal
    table: bytearray = field(default_factory=lambda: bytearray(64))
    position: float = 512.0
    mute: bool = False  # fault: never answer
    lost: int = 0  # fault: the next n status packets are never sent
    baud: int = 1_000_000  # the rate the servo listens at
    crc_faults: int = 0  # fault: corrupt the CRC of the next n status packets

    def __post_init__(self) -> None:
        t = XL320_TABLE
        self.put(t.model_number, self.model, 2)
        self.table[2] = 29  # firmware
        self.table[t.id] = self.id
        self.table[t.baud] = 3  # 1 Mbps
        self.put(t.cw_limit, 0, 2)
        self.put(t.ccw_limit, 1023, 2)
        self.table[11] = 2  # joint mode
        self.table[t.temperature_limit] = 65
        self.table[t.min_voltage] = 60
        self.table[t.max_voltage] = 90
        self.put(t.max_torque, 1023, 2)
        self.put(t.goal_position, 512, 2)
        self.put(t.torque_limit, 1023, 2)
        self.table[t.present_voltage] = 74
        self.table[t.present_temperature] = 31
        self.sync_present()

    def put(self, addr: int, value: int, size: int) -> None:
        self.table[addr:addr + size] = int(value).to_bytes(size, "little")

    def get(self, addr: int, size: int) -> int:
        return int.from_bytes(self.table[addr:addr + size], "little")

    @property
    def torque(self) -> bool:
        return self.table[XL320_TABLE.torque_enable] == 1

    def sync_present(self) -> None:
        self.put(XL320_TABLE.present_position, int(round(self.position)), 2)

    def step(self, dt: float) -> None:
        if self.torque and not self.table[XL320_TABLE.hardware_error] & HW_OVERLOAD:
            goal = self.get(XL320_TABLE.goal_position, 2)
            lo, hi = self.get(XL320_TABLE.cw_limit, 2), self.get(XL320_TABLE.ccw_limit, 2)
            goal = min(max(goal, lo), hi)
            a = 1.0 - pow(2.718281828, -dt / self.tau_s)
            self.position += (goal - self.position) * a
        self.sync_present()

    def write(self, addr: int, data: bytes) -> int:
        """Apply a write; the status error byte (0 = fine)."""
        if addr + len(data) > len(self.table):
            return ERR_DATA_RANGE
        if addr < EEPROM_END and self.torque:
            return ERR_ACCESS
        self.table[addr:addr + len(data)] = data
        return 0

    def error_byte(self, err: int = 0) -> int:
        return err | (ALERT if self.table[XL320_TABLE.hardware_error] else 0)

    def overheat(self) -> None:
        self.table[XL320_TABLE.present_temperature] = 80
        self.table[XL320_TABLE.hardware_error] |= HW_OVERHEAT
        self.table[XL320_TABLE.torque_enable] = 0

    def overload(self) -> None:
        self.put(XL320_TABLE.present_load, 1023 + 1024, 2)
        self.table[XL320_TABLE.hardware_error] |= HW_OVERLOAD
        self.table[XL320_TABLE.torque_enable] = 0


class ServoEmulator:
    """Servos on a pty: `emulator.port` is the path to hand to `PortHandler`. Use as a context manager."""

    def __init__(self, ids=(1, 2, 3, 4), tick_s: float = 0.002):
        self.servos = {i: EmulatedServo(i) for i in ids}
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self.slave)
        self.port = os.ttyname(self.slave)
        self.tick_s = tick_s
        self.wire: list[bytes] = []  # every instruction packet received, unstuffed
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="servo-emulator", daemon=True)

    def __enter__(self) -> "ServoEmulator":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass

    # faults -----------------------------------------------------------------------------------------
    def mute(self, servo_id: int, on: bool = True) -> None:
        self.servos[servo_id].mute = on

    def corrupt(self, servo_id: int, packets: int = 1) -> None:
        self.servos[servo_id].crc_faults = packets

    def drop(self, servo_id: int, packets: int = 1) -> None:
        """The servo's next `packets` status packets are lost (a bus that is just coming up)."""
        self.servos[servo_id].lost = packets

    def port_baud(self) -> int | None:
        """The baud rate the port is set to now (by whoever opened it), None if it is not a standard one."""
        try:
            speed = termios.tcgetattr(self.slave)[5]
        except (termios.error, OSError):
            return None
        return _SPEEDS.get(speed)

    def overheat(self, servo_id: int) -> None:
        with self.lock:
            self.servos[servo_id].overheat()

    def overload(self, servo_id: int) -> None:
        with self.lock:
            self.servos[servo_id].overload()

    def torques(self) -> dict[int, bool]:
        """Each servo's torque enable register."""
        with self.lock:
            return {i: s.torque for i, s in self.servos.items()}

    def goals(self) -> dict[int, int]:
        with self.lock:
            return {i: s.get(XL320_TABLE.goal_position, 2) for i, s in self.servos.items()}

    # the wire -------------------------------------------------------------------------------------
    def _serve(self) -> None:
        buf = bytearray()
        last = time.monotonic()
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.master], [], [], self.tick_s)
            except (OSError, ValueError):
                return
            now = time.monotonic()
            with self.lock:
                for s in self.servos.values():
                    s.step(now - last)
            last = now
            if not ready:
                continue
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            buf.extend(chunk)
            while True:
                packet = self._take_packet(buf)
                if packet is None:
                    break
                self._handle(packet)

    @staticmethod
    def _take_packet(buf: bytearray) -> bytes | None:
        """Cut the first complete packet out of buf (None if there is none yet)."""
        start = buf.find(HEADER)
        if start < 0:
            del buf[:-3]
            return None
        del buf[:start]
        if len(buf) < 7:
            return None
        length = buf[5] | (buf[6] << 8)
        total = 7 + length
        if len(buf) < total:
            return None
        packet = bytes(buf[:total])
        del buf[:total]
        return packet

    def _handle(self, packet: bytes) -> None:
        crc = packet[-2] | (packet[-1] << 8)
        sid, inst = packet[4], packet[7]
        body = unstuff(packet[8:-2])
        self.wire.append(packet[:8] + body + packet[-2:])
        if crc16(packet[:-2]) != crc:
            if sid in self.servos:
                self._status(self.servos[sid], ERR_CRC, b"")
            return
        with self.lock:
            if inst == SYNC_WRITE:
                addr, size = body[0] | (body[1] << 8), body[2] | (body[3] << 8)
                for i in range(4, len(body), size + 1):
                    s = self.servos.get(body[i])
                    if s is not None:
                        s.write(addr, body[i + 1:i + 1 + size])
                return
            targets = list(self.servos.values()) if sid == BROADCAST else [self.servos[sid]] if sid in self.servos else []
            for s in targets:
                if inst == PING:
                    self._status(s, 0, s.model.to_bytes(2, "little") + bytes([s.table[2]]))
                elif inst == READ:
                    addr, size = body[0] | (body[1] << 8), body[2] | (body[3] << 8)
                    if addr + size > len(s.table):
                        self._status(s, ERR_DATA_RANGE, b"")
                    else:
                        self._status(s, 0, bytes(s.table[addr:addr + size]))
                elif inst == WRITE:
                    addr = body[0] | (body[1] << 8)
                    err = s.write(addr, body[2:])
                    if sid != BROADCAST:  # a broadcast write is answered by no one
                        self._status(s, err, b"")
                else:
                    self._status(s, ERR_INSTRUCTION, b"")

    def _status(self, s: EmulatedServo, err: int, params: bytes) -> None:
        if s.mute:
            return
        baud = self.port_baud()
        if baud is not None and baud != s.baud:
            return
        if s.lost > 0:
            s.lost -= 1
            return
        body = stuff(bytes([STATUS, s.error_byte(err)]) + params)
        head = HEADER + bytes([s.id]) + (len(body) + 2).to_bytes(2, "little")
        crc = crc16(head + body)
        if s.crc_faults > 0:
            s.crc_faults -= 1
            crc ^= 0xFFFF
        try:
            os.write(self.master, head + body + crc.to_bytes(2, "little"))
        except OSError:
            pass
