"""A simulated Dynamixel protocol 2.0 bus on a pseudo-terminal, for the real `dynamixel-sdk` client to talk to.

A thread reads the pty's master side, parses instruction packets (header
FF FF FD 00, id, length, instruction, parameters, CRC-16 with polynomial 0x8005,
byte stuffing FF FF FD -> FF FF FD FD) and answers PING, READ, WRITE and
SYNC_READ with status packets carrying correct CRCs, from a control table per
motor (model number at 0, torque enable at 64, present position at 132). A
packet with a bad CRC gets no answer, as on a real bus. The test moves the
"arm" with `set_positions`.
"""

from __future__ import annotations

import os
import select
import struct
import threading
import tty
from collections import Counter
from collections.abc import Mapping

HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])
BROADCAST_ID = 0xFE
PING, READ, WRITE, SYNC_READ, STATUS = 0x01, 0x02, 0x03, 0x82, 0x55
MODEL_NUMBER_XL330 = 1200  # XL330-M288-T, a common leader-arm servo
FIRMWARE = 52
ADDR_MODEL, ADDR_TORQUE, ADDR_POSITION = 0, 64, 132


def crc16(data: bytes) -> int:
    """CRC-16 of protocol 2.0 (polynomial 0x8005, initial 0, no reflection), bit by bit."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def stuff(body: bytes, before: bytes) -> bytes:
    """Insert FD after every FF FF FD in `body` (instruction on), looking back into `before` (the header)."""
    out = bytearray(before)
    for byte in body:
        out.append(byte)
        if out[-3:] == b"\xff\xff\xfd" and len(out) - len(before) >= 1:
            out.append(0xFD)
    return bytes(out[len(before):])


def unstuff(body: bytes, before: bytes) -> bytes:
    out = bytearray(before)
    skip = False
    for byte in body:
        if skip:
            skip = False
            if byte == 0xFD:
                continue
        out.append(byte)
        if out[-3:] == b"\xff\xff\xfd":
            skip = True
    return bytes(out[len(before):])


def status_packet(motor: int, params: bytes, error: int = 0) -> bytes:
    body = stuff(bytes([STATUS, error]) + params, HEADER + bytes([motor]) + b"\x00\x00")
    head = HEADER + bytes([motor]) + struct.pack("<H", len(body) + 2)
    packet = head + body
    return packet + struct.pack("<H", crc16(packet))


class SimulatedDynamixelBus:
    """Motors `positions` {id: ticks} behind the pty `port` (a /dev/pts path); `close()` stops it."""

    def __init__(self, positions: Mapping[int, int]) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line discipline: bytes pass as they are
        self.port = os.ttyname(self._slave)
        self._lock = threading.Lock()
        self.tables = {motor: bytearray(256) for motor in positions}
        for table in self.tables.values():
            table[ADDR_MODEL:ADDR_MODEL + 2] = struct.pack("<H", MODEL_NUMBER_XL330)
            table[ADDR_TORQUE] = 1
        self.set_positions(positions)
        self.instructions: Counter[int] = Counter()
        self.bad_crc = 0
        self.mute = False  # True: the bus goes silent (unplugged arm)
        self.pings: Counter[int] = Counter()  # {id: pings addressed to it}
        self.missed_pings: Counter[int] = Counter()  # {id: n}: that motor leaves its next n pings unanswered
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def set_positions(self, positions: Mapping[int, int]) -> None:
        with self._lock:
            for motor, ticks in positions.items():
                self.tables[motor][ADDR_POSITION:ADDR_POSITION + 4] = struct.pack("<i", int(ticks))

    def torque(self, motor: int) -> int:
        return self.tables[motor][ADDR_TORQUE]

    def _serve(self) -> None:
        buffer = bytearray()
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.05)
            if not ready:
                continue
            try:
                buffer += os.read(self._master, 4096)
            except OSError:
                return
            while True:
                start = buffer.find(HEADER)
                if start < 0:
                    del buffer[:-3]
                    break
                del buffer[:start]
                if len(buffer) < 7:
                    break
                total = 7 + struct.unpack_from("<H", buffer, 5)[0]
                if len(buffer) < total:
                    break
                packet, buffer = bytes(buffer[:total]), buffer[total:]
                self._answer(packet)

    def _answer(self, packet: bytes) -> None:
        if crc16(packet[:-2]) != struct.unpack_from("<H", packet, len(packet) - 2)[0]:
            self.bad_crc += 1
            return
        motor = packet[4]
        body = unstuff(packet[7:-2], packet[:7])
        instruction, params = body[0], body[1:]
        self.instructions[instruction] += 1
        replies = []
        with self._lock:
            if instruction == PING:
                targets = sorted(self.tables) if motor == BROADCAST_ID else [motor] if motor in self.tables else []
                self.pings.update(targets)
                missed = [m for m in targets if self.missed_pings[m] > 0]
                for m in missed:
                    self.missed_pings[m] -= 1
                targets = [m for m in targets if m not in missed]
                replies = [status_packet(m, self.tables[m][0:2] + bytes([FIRMWARE])) for m in targets]
            elif instruction == READ and motor in self.tables:
                address, length = struct.unpack_from("<HH", params)
                replies = [status_packet(motor, bytes(self.tables[motor][address:address + length]))]
            elif instruction == WRITE and motor in self.tables:
                address = struct.unpack_from("<H", params)[0]
                data = params[2:]
                self.tables[motor][address:address + len(data)] = data
                replies = [status_packet(motor, b"")]
            elif instruction == SYNC_READ:
                address, length = struct.unpack_from("<HH", params)
                replies = [status_packet(m, bytes(self.tables[m][address:address + length]))
                           for m in params[4:] if m in self.tables]
        for reply in replies if not self.mute else []:
            os.write(self._master, reply)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
