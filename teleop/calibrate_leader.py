"""`dpl calibrate-leader --port PORT [--task stack] [--out FILE]`: write the leader arm's calibration JSON.

The procedure, two poses, each held still while Enter is pressed:

1. Zero pose: every leader joint where the follower's joint is at 0 rad, and
   the gripper fully open. Gives each joint's `zero_ticks` and `open_ticks`.
2. Quarter turn: every joint turned by roughly +90 degrees, the way the
   follower's joint turns for a positive angle, and the gripper fully closed.
   Gives each joint's `sign` (the leader may be mounted mirrored) and
   `closed_ticks`. A joint that moved less than `MIN_TURN_DEG` is refused: the
   sign would be a guess.

`scale` stays 1 (a leader built from the same servos turns 1:1); edit it in the
file for a geared leader. Each pose is the median of `SAMPLES` sync reads, so
one garbled packet or a tremor changes nothing. Nothing is written unless both
poses passed, and the file is replaced atomically.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from teleop.devices.device import DeviceError
from teleop.devices.dynamixel_bus import DEFAULT_BAUDRATE, DynamixelBus
from teleop.devices.leader_calibration import (
    DEFAULT_PATH,
    RAD_PER_TICK,
    GripperCalibration,
    JointCalibration,
    LeaderCalibration,
)

SAMPLES = 5
MAX_READ_TRIES = 20
MIN_TURN_DEG = 30.0  # a quarter turn, give or take a lot; less and the sign is noise
MIN_GRIPPER_TICKS = 50  # about 4 degrees of gripper travel between open and closed
ZERO_POSE = ("Pose 1 of 2: put every leader joint where the follower's joint is at 0 rad, open the gripper "
             "fully, hold still and press Enter.")
TURN_POSE = ("Pose 2 of 2: turn every joint about +90 degrees (the follower's positive direction), close the "
             "gripper fully, hold still and press Enter.")


def measure_pose(bus: DynamixelBus, samples: int = SAMPLES) -> np.ndarray:
    """Median reading (len(ids),) [ticks] over `samples` good sync reads."""
    readings = []
    for _ in range(MAX_READ_TRIES):
        ticks = bus.read_positions()
        if ticks is not None:
            readings.append(ticks)
            if len(readings) == samples:
                return np.median(np.stack(readings), axis=0).round().astype(np.int64)
    raise DeviceError(f"{bus.port_name}: only {len(readings)} of {MAX_READ_TRIES} sync reads came back whole")


def calibrate(bus: DynamixelBus, task: str, joint_names: Sequence[str],
              wait: Callable[[str], None]) -> LeaderCalibration:
    """Run the two-pose procedure on an open bus whose ids are the joints in order, then the gripper.

    wait(text): show `text` and return once the person holds that pose.
    """
    if len(bus.ids) != len(joint_names) + 1:
        raise DeviceError(f"the {task} arm has {len(joint_names)} joints plus a gripper, so it needs "
                          f"{len(joint_names) + 1} motor ids, got {len(bus.ids)}: {bus.ids}")
    wait(ZERO_POSE)
    zero = measure_pose(bus)
    wait(TURN_POSE)
    turned = measure_pose(bus)
    joints = []
    for k, name in enumerate(joint_names):
        turn_deg = math.degrees(float(turned[k] - zero[k]) * RAD_PER_TICK)
        if abs(turn_deg) < MIN_TURN_DEG:
            raise DeviceError(f"joint {name!r} (id {bus.ids[k]}) turned {turn_deg:+.1f} deg between the poses; "
                              f"turn each joint about 90 deg (at least {MIN_TURN_DEG:g})")
        joints.append(JointCalibration(name, bus.ids[k], int(zero[k]), 1 if turn_deg > 0 else -1, 1.0))
    opened, closed = int(zero[-1]), int(turned[-1])
    if abs(closed - opened) < MIN_GRIPPER_TICKS:
        raise DeviceError(f"gripper (id {bus.ids[-1]}) moved {closed - opened} ticks between open and closed; "
                          f"open and close it fully (at least {MIN_GRIPPER_TICKS})")
    return LeaderCalibration(task, bus.port_name, bus.baudrate, tuple(joints),
                             GripperCalibration(bus.ids[-1], opened, closed))


def _wait_for_enter(text: str) -> None:
    typer.echo(text)
    if not sys.stdin.readline():
        raise DeviceError("calibration needs Enter pressed at each pose; stdin closed first")


app = typer.Typer(add_completion=False)


@app.command(help="Calibrate a Dynamixel leader arm in two poses and write its JSON (see README, Leader arm).")
def calibrate_leader(
    port: Annotated[str, typer.Option("--port", help="serial port of the bus adapter, e.g. /dev/ttyUSB0")],
    task: Annotated[str, typer.Option("--task", help="the follower: stack, towel or handover")] = "stack",
    ids: Annotated[str, typer.Option("--ids", help="motor ids, joints in order then the gripper "
                                                   "(default 1..J+1)")] = "",
    baudrate: Annotated[int, typer.Option("--baudrate", help="bus rate in bit/s")] = DEFAULT_BAUDRATE,
    out: Annotated[Path, typer.Option("--out", help="calibration file to write")] = DEFAULT_PATH,
) -> None:
    from teleop.scenes import scene_class

    joint_names = scene_class(task).joint_names
    try:
        motor_ids = [int(part) for part in ids.split(",")] if ids else list(range(1, len(joint_names) + 2))
    except ValueError:
        raise DeviceError(f"--ids must be comma-separated numbers, got {ids!r}") from None
    with DynamixelBus(port, motor_ids, baudrate) as bus:
        calibration = calibrate(bus, task, joint_names, _wait_for_enter)
    path = calibration.save(out)
    for joint in calibration.joints:
        typer.echo(f"  {joint.name:>16}: id {joint.id}, zero {joint.zero_ticks} ticks, sign {joint.sign:+d}")
    gripper = calibration.gripper
    typer.echo(f"  {'gripper':>16}: id {gripper.id}, open {gripper.open_ticks}, closed {gripper.closed_ticks} ticks")
    typer.echo(f"wrote {path}")
