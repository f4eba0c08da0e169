"""A Dynamixel protocol 2.0 bus through `dynamixel-sdk`: open, ping, torque off, one sync read of positions.

X-series control table (ROBOTIS e-Manual, XL330/XM430): Torque Enable at
address 64 (1 byte), Present Position at 132 (4 bytes, signed, 4096 ticks per
turn). A leader arm is moved by hand, so its torque is switched off.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from teleop.devices.device import DeviceError

ADDR_TORQUE_ENABLE = 64
ADDR_PRESENT_POSITION = 132
LEN_PRESENT_POSITION = 4
TICKS_PER_TURN = 4096
DEFAULT_BAUDRATE = 1_000_000
PROTOCOL = 2.0
PING_TRIES = 3  # a motor just powered up, or a noisy cable, can miss one status packet


def _signed32(value: int) -> int:
    return value - (1 << 32) if value >= 1 << 31 else value


class DynamixelBus:
    """The motors `ids` on serial `port` at `baudrate` [bit/s]; use as a context manager."""

    def __init__(self, port: str, ids: Sequence[int], baudrate: int = DEFAULT_BAUDRATE) -> None:
        ids = [int(i) for i in ids]
        if not ids or len(set(ids)) != len(ids) or not all(0 <= i <= 252 for i in ids):
            raise DeviceError(f"Dynamixel ids must be distinct numbers in 0..252, got {list(ids)}")
        self.port_name, self.ids, self.baudrate = str(port), ids, int(baudrate)
        self._port = None
        self._sync_read = None

    def open(self) -> None:
        """Open the port, check that every motor answers a ping (up to PING_TRIES each), switch torque off."""
        from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, PacketHandler, PortHandler

        self._port = PortHandler(self.port_name)
        self._packets = PacketHandler(PROTOCOL)
        try:
            opened = self._port.setBaudRate(self.baudrate)  # opens the port at that rate (False: unsupported)
        except Exception as error:  # pyserial raises SerialException (an OSError) with errno text
            self._port = None
            raise DeviceError(f"cannot open Dynamixel port {self.port_name}: {error}") from None
        if not opened:
            self.close()
            raise DeviceError(f"cannot open Dynamixel port {self.port_name} at {self.baudrate} bit/s")
        for motor in self.ids:
            for _ in range(PING_TRIES):
                _, result, _ = self._packets.ping(self._port, motor)
                if result == COMM_SUCCESS:
                    break
            if result != COMM_SUCCESS:
                self.close()
                raise DeviceError(f"Dynamixel id {motor} on {self.port_name} does not answer a ping in "
                                  f"{PING_TRIES} tries ({self._packets.getTxRxResult(result)}); "
                                  "check power, id and baud rate")
        for motor in self.ids:
            self._packets.write1ByteTxRx(self._port, motor, ADDR_TORQUE_ENABLE, 0)
        self._sync_read = GroupSyncRead(self._port, self._packets, ADDR_PRESENT_POSITION, LEN_PRESENT_POSITION)
        for motor in self.ids:
            self._sync_read.addParam(motor)

    def read_positions(self) -> np.ndarray | None:
        """Present positions (len(ids),) [ticks] from one sync read, or None if the bus garbled it."""
        from dynamixel_sdk import COMM_SUCCESS

        if self._sync_read is None:
            raise RuntimeError("DynamixelBus: open() comes before read_positions()")
        if self._sync_read.txRxPacket() != COMM_SUCCESS:
            return None
        values = []
        for motor in self.ids:
            if not self._sync_read.isAvailable(motor, ADDR_PRESENT_POSITION, LEN_PRESENT_POSITION):
                return None
            values.append(_signed32(self._sync_read.getData(motor, ADDR_PRESENT_POSITION, LEN_PRESENT_POSITION)))
        return np.array(values, dtype=np.int64)

    def close(self) -> None:
        """Close the port; safe to call twice."""
        if self._port is not None:
            if self._port.is_open:
                self._port.closePort()
            self._port = None
        self._sync_read = None

    def __enter__(self) -> DynamixelBus:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
