"""A leader arm: the follower copies the joint angles of a hand-moved Dynamixel arm.

Each tick reads every motor's Present Position in one protocol 2.0 sync read,
turns the joints' ticks into radians and the gripper's into 0..1 through the
calibration file (`leader_calibration.py`, written by `dpl calibrate-leader`).
A garbled read holds the last command; `MAX_MISSED_READS` in a row end the
session with a DeviceError (the arm was unplugged or lost power).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from teleop.devices.device import Device, DeviceError, register
from teleop.devices.dynamixel_bus import DynamixelBus
from teleop.devices.leader_calibration import DEFAULT_PATH, LeaderCalibration, load_calibration

if TYPE_CHECKING:
    from teleop.scenes.scene import Command, Scene

MAX_MISSED_READS = 5


@register
class LeaderArm(Device):
    """Options: `calibration` file (default ./leader_calibration.json), `port` and `baudrate` (default: the file's)."""

    name = "leader"
    interactive = True

    def __init__(self, calibration: str | Path | None = None, port: str | None = None,
                 baudrate: int | None = None) -> None:
        self.calibration_path = Path(calibration) if calibration is not None else DEFAULT_PATH
        self.calibration: LeaderCalibration = load_calibration(self.calibration_path)
        self.port = port or self.calibration.port
        if not self.port:
            raise DeviceError(f"{self.calibration_path}: names no port; pass --port")
        self.baudrate = int(baudrate or self.calibration.baudrate)
        self._bus: DynamixelBus | None = None
        self._missed = 0

    def connect(self, scene: Scene, rate_hz: float) -> None:
        names = tuple(joint.name for joint in self.calibration.joints)
        if names != tuple(scene.joint_names):
            raise DeviceError(f"{self.calibration_path}: calibrates joints {', '.join(names)}, but the "
                              f"{scene.name} arm has {', '.join(scene.joint_names)}; "
                              f"run `dpl calibrate-leader --task {scene.name}`")
        self._bus = DynamixelBus(self.port, self.calibration.ids, self.baudrate)
        self._bus.open()
        self._missed = 0

    def read(self, obs: Mapping[str, np.ndarray]) -> Command | None:
        from teleop.scenes.scene import Command

        if self._bus is None:
            raise RuntimeError("leader: connect() comes before read()")
        ticks = self._bus.read_positions()
        if ticks is None:
            self._missed += 1
            if self._missed >= MAX_MISSED_READS:
                raise DeviceError(f"leader arm on {self.port} stopped answering ({self._missed} reads in a row)")
            return None
        self._missed = 0
        return Command(joints=self.calibration.joint_angles(ticks[:-1]),
                       gripper=self.calibration.gripper_closure(int(ticks[-1])))

    def close(self) -> None:
        if self._bus is not None:
            self._bus.close()
            self._bus = None
