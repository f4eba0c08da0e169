"""The leader arm's calibration file (JSON): per joint an offset, a sign and a scale; the gripper's range.

    angle [rad] = sign * scale * (ticks - zero_ticks) * 2 pi / 4096
    gripper [0 open .. 1 closed] = (ticks - open_ticks) / (closed_ticks - open_ticks), clipped

`dpl calibrate-leader` writes it (see `teleop/calibrate_leader.py` for the
procedure); the leader device reads it. A file from elsewhere is checked key by
key: a missing or wrong value is a one-line DeviceError naming the file and key.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dpl_data.dataset import write_json_atomic
from teleop.devices.device import DeviceError
from teleop.devices.dynamixel_bus import DEFAULT_BAUDRATE, TICKS_PER_TURN

FORMAT = "dpl-leader-calibration"
VERSION = 1
DEFAULT_PATH = Path("leader_calibration.json")
RAD_PER_TICK = 2 * math.pi / TICKS_PER_TURN


@dataclass(frozen=True)
class JointCalibration:
    name: str          # the follower joint it drives
    id: int            # Dynamixel id
    zero_ticks: int    # reading at the follower's 0 rad
    sign: int          # +1 or -1: leader and follower turn the same or opposite ways
    scale: float = 1.0  # follower radians per leader radian (1 for a leader built like the follower)


@dataclass(frozen=True)
class GripperCalibration:
    id: int
    open_ticks: int
    closed_ticks: int


@dataclass(frozen=True)
class LeaderCalibration:
    task: str
    port: str
    baudrate: int
    joints: tuple[JointCalibration, ...]
    gripper: GripperCalibration

    @property
    def ids(self) -> list[int]:
        """Every motor id: the joints in order, then the gripper."""
        return [joint.id for joint in self.joints] + [self.gripper.id]

    def joint_angles(self, ticks: np.ndarray) -> np.ndarray:
        """(J,) follower joint angles [rad] from the joints' readings (J,) [ticks]."""
        zero = np.array([j.zero_ticks for j in self.joints], dtype=np.float64)
        gain = np.array([j.sign * j.scale for j in self.joints], dtype=np.float64)
        return gain * (np.asarray(ticks, dtype=np.float64) - zero) * RAD_PER_TICK

    def gripper_closure(self, ticks: int) -> float:
        """0 open .. 1 closed from the gripper motor's reading [ticks]."""
        span = self.gripper.closed_ticks - self.gripper.open_ticks
        return float(np.clip((ticks - self.gripper.open_ticks) / span, 0.0, 1.0))

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION, "task": self.task, "port": self.port,
                "baudrate": self.baudrate, "joints": [asdict(j) for j in self.joints],
                "gripper": asdict(self.gripper)}

    def save(self, path: str | Path) -> Path:
        """Write atomically (temp file + rename): a killed calibration leaves the old file whole."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, self.to_json())
        return path


def _field(source: Path, table: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    value = table.get(key) if isinstance(table, dict) else None
    if value is None or isinstance(value, bool) or not isinstance(value, kind):
        raise DeviceError(f"{source}: {where}{key} is missing or not {getattr(kind, '__name__', 'a number')}, "
                          f"got {value!r}")
    return value


def load_calibration(path: str | Path) -> LeaderCalibration:
    """Read and check a calibration file."""
    source = Path(path)
    try:
        data = json.loads(source.read_text())
    except FileNotFoundError:
        raise DeviceError(f"{source}: no leader calibration here; run `dpl calibrate-leader --port PORT`") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise DeviceError(f"{source}: not a readable JSON calibration ({error})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise DeviceError(f"{source}: not a leader calibration (format should be {FORMAT!r})")
    if data.get("version") != VERSION:
        raise DeviceError(f"{source}: calibration version {data.get('version')!r}; this dpl reads {VERSION}")
    raw_joints = data.get("joints")
    if not isinstance(raw_joints, list) or not raw_joints:
        raise DeviceError(f"{source}: joints must be a non-empty list")
    joints = []
    for k, raw in enumerate(raw_joints):
        where = f"joints[{k}]."
        sign = _field(source, raw, "sign", int, where)
        scale = float(_field(source, raw, "scale", (int, float), where))
        if sign not in (1, -1) or not (math.isfinite(scale) and 0 < abs(scale) <= 10):
            raise DeviceError(f"{source}: {where}sign must be 1 or -1 and scale in (0, 10], got {sign}, {scale}")
        joints.append(JointCalibration(_field(source, raw, "name", str, where), _field(source, raw, "id", int, where),
                                       _field(source, raw, "zero_ticks", int, where), sign, scale))
    raw_gripper = data.get("gripper")
    gripper = GripperCalibration(*(_field(source, raw_gripper, key, int, "gripper.")
                                   for key in ("id", "open_ticks", "closed_ticks")))
    if gripper.open_ticks == gripper.closed_ticks:
        raise DeviceError(f"{source}: gripper.open_ticks and closed_ticks are equal ({gripper.open_ticks})")
    ids = [j.id for j in joints] + [gripper.id]
    if len(set(ids)) != len(ids):
        raise DeviceError(f"{source}: motor ids repeat: {ids}")
    baudrate = data.get("baudrate", DEFAULT_BAUDRATE)
    return LeaderCalibration(str(data.get("task", "")), str(data.get("port", "")), int(baudrate),
                             tuple(joints), gripper)
