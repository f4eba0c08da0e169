"""The leader arm and `dpl calibrate-leader` against a simulated Dynamixel bus on a pty (real dynamixel-sdk code)."""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from dpl_data.cli import main as dpl_main
from teleop.calibrate_leader import TURN_POSE, ZERO_POSE, calibrate
from teleop.devices import DeviceError, make_device
from teleop.devices.dynamixel_bus import PING_TRIES, DynamixelBus
from teleop.devices.leader import MAX_MISSED_READS
from teleop.devices.leader_calibration import (
    GripperCalibration,
    JointCalibration,
    LeaderCalibration,
    load_calibration,
)
from teleop.scenes import make_scene
from tests.dynamixel_sim import SimulatedDynamixelBus, crc16

STACK_JOINTS = ("shoulder", "elbow", "wrist")
QUARTER_TURN = 1024  # ticks


@pytest.fixture
def sim():
    bus = SimulatedDynamixelBus({1: 2048, 2: 2048, 3: 2048, 4: 1500})
    yield bus
    bus.close()


def stack_calibration(port: str, signs=(1, -1, 1)) -> LeaderCalibration:
    joints = tuple(JointCalibration(name, k + 1, 2048, sign, 1.0)
                   for k, (name, sign) in enumerate(zip(STACK_JOINTS, signs, strict=True)))
    return LeaderCalibration("stack", port, 1_000_000, joints, GripperCalibration(4, 1500, 2300))


def test_sim_crc_is_the_sdks_crc():
    from dynamixel_sdk import PacketHandler

    data = bytes(range(256)) + os.urandom(64)
    assert crc16(data) == PacketHandler(2.0).updateCRC(0, list(data), len(data))


def test_sync_read_returns_every_position_including_negative_and_byte_stuffed_ones(sim):
    # 0x00FDFFFF goes on the wire as FF FF FD 00: the status packet needs byte stuffing
    sim.set_positions({1: 0, 2: -300, 3: 0x00FDFFFF, 4: 4095})
    with DynamixelBus(sim.port, [1, 2, 3, 4]) as bus:
        assert bus.read_positions().tolist() == [0, -300, 0x00FDFFFF, 4095]
    # one sync read; every motor pinged (twice if its answer came late, as on a loaded machine)
    assert sim.instructions[0x82] == 1 and set(sim.pings) == {1, 2, 3, 4}
    assert sim.bad_crc == 0


def test_connecting_switches_the_leaders_torque_off(sim, tmp_path: Path):
    path = stack_calibration(sim.port).save(tmp_path / "leader.json")
    scene = make_scene("stack")
    with make_device("leader", calibration=path) as leader:
        leader.connect(scene, 10.0)
        assert [sim.torque(m) for m in (1, 2, 3, 4)] == [0, 0, 0, 0]
    scene.close()


def test_follower_copies_the_calibrated_leader_joints_and_gripper(sim, tmp_path: Path):
    path = stack_calibration(sim.port).save(tmp_path / "leader.json")
    # leader: shoulder +1/8 turn, elbow -1/4 turn on a mirrored servo (sign -1), wrist -1/8 turn; gripper 3/4 shut
    sim.set_positions({1: 2048 + 512, 2: 2048 - 1024, 3: 2048 - 512, 4: 1500 + 600})
    scene = make_scene("stack")
    obs = scene.reset("C", 0)
    with make_device("leader", calibration=path) as leader:
        leader.connect(scene, 10.0)
        command = None
        for _ in range(15):
            command = leader.read(obs) or command  # None: a read came late; hold, as the recorder does
            if command is not None:
                scene.command(command)
            scene.advance(0.1)
            obs = scene.observe(images=False)
    scene.close()
    expected = [math.pi / 4, math.pi / 2, -math.pi / 4]
    assert command.joints.tolist() == pytest.approx(expected, abs=1e-9)
    assert command.gripper == pytest.approx(0.75)
    assert obs["obs/joints"].tolist() == pytest.approx(expected, abs=0.02)  # the follower got there


def test_silent_bus_holds_the_last_command_then_fails(sim, tmp_path: Path):
    path = stack_calibration(sim.port).save(tmp_path / "leader.json")
    scene = make_scene("stack")
    with make_device("leader", calibration=path) as leader:
        leader.connect(scene, 10.0)
        assert leader.read({}) is not None
        sim.mute = True
        assert [leader.read({}) for _ in range(MAX_MISSED_READS - 1)] == [None] * (MAX_MISSED_READS - 1)
        with pytest.raises(DeviceError, match="stopped answering"):
            leader.read({})
    scene.close()


def test_missing_motor_is_a_one_line_error(sim, tmp_path: Path):
    with pytest.raises(DeviceError, match=r"id 9 on .* does not answer a ping"):
        DynamixelBus(sim.port, [1, 9]).open()


def test_a_motor_that_misses_two_pings_is_found_on_the_third(sim):
    sim.missed_pings[3] = 2
    with DynamixelBus(sim.port, [1, 2, 3, 4]) as bus:
        assert bus.read_positions().tolist() == [2048, 2048, 2048, 1500]
    assert sim.pings[3] >= 3 and sim.missed_pings[3] == 0


def test_a_motor_that_misses_every_try_is_a_one_line_error(sim):
    sim.missed_pings[3] = PING_TRIES
    with pytest.raises(DeviceError, match=rf"id 3 on .* does not answer a ping in {PING_TRIES} tries"):
        DynamixelBus(sim.port, [1, 2, 3, 4]).open()
    assert sim.pings[3] == PING_TRIES and sim.pings[4] == 0  # it gives up on id 3 before id 4


def test_unopenable_port_is_a_one_line_error(tmp_path: Path):
    with pytest.raises(DeviceError, match="cannot open Dynamixel port"):
        DynamixelBus(str(tmp_path / "ttyNothing"), [1]).open()


def test_calibration_for_another_arm_is_refused_at_connect(sim, tmp_path: Path):
    path = stack_calibration(sim.port).save(tmp_path / "leader.json")
    scene = make_scene("handover")
    with pytest.raises(DeviceError, match=r"leader\.json: calibrates joints shoulder, elbow, wrist, but the handover"):
        make_device("leader", calibration=path).connect(scene, 50.0)
    scene.close()


def test_two_pose_calibration_finds_offsets_signs_and_gripper_range(sim):
    poses = iter([{1: 1900, 2: 2200, 3: 2048, 4: 1400},  # zero pose, gripper open
                  {1: 1900 + QUARTER_TURN, 2: 2200 - 1000, 3: 2048 + 900, 4: 2400}])  # elbow mounted mirrored
    shown = []

    def hold_next_pose(text: str) -> None:
        shown.append(text)
        sim.set_positions(next(poses))

    with DynamixelBus(sim.port, [1, 2, 3, 4]) as bus:
        calibration = calibrate(bus, "stack", STACK_JOINTS, hold_next_pose)
    assert shown == [ZERO_POSE, TURN_POSE]
    assert [(j.name, j.id, j.zero_ticks, j.sign, j.scale) for j in calibration.joints] == [
        ("shoulder", 1, 1900, 1, 1.0), ("elbow", 2, 2200, -1, 1.0), ("wrist", 3, 2048, 1, 1.0)]
    assert (calibration.gripper.open_ticks, calibration.gripper.closed_ticks) == (1400, 2400)
    # the second pose reads as about +90 degrees on every joint, whichever way its servo is mounted
    angles = calibration.joint_angles(np.array([1900 + QUARTER_TURN, 2200 - 1000, 2048 + 900]))
    assert np.degrees(angles).tolist() == pytest.approx([90.0, 87.9, 79.1], abs=0.1)


class _EnterMovesTheArm(io.StringIO):
    """stdin for the CLI: each Enter first puts the simulated arm into the next pose."""

    def __init__(self, sim: SimulatedDynamixelBus, poses: list[dict[int, int]]) -> None:
        super().__init__()
        self.sim, self.poses = sim, list(poses)

    def readline(self, *args: object) -> str:
        if not self.poses:
            return ""
        self.sim.set_positions(self.poses.pop(0))
        return "\n"


def test_calibrate_leader_command_writes_the_json_the_leader_reads(sim, tmp_path: Path, monkeypatch, capsys):
    out = tmp_path / "cal" / "leader.json"
    monkeypatch.setattr("sys.stdin", _EnterMovesTheArm(sim, [
        {1: 2048, 2: 2048, 3: 2048, 4: 1000}, {1: 3072, 2: 1024, 3: 3000, 4: 1800}]))
    code = dpl_main(["calibrate-leader", "--port", sim.port, "--task", "stack", "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert ZERO_POSE in printed and TURN_POSE in printed and f"wrote {out}" in printed
    data = json.loads(out.read_text())
    assert data["format"] == "dpl-leader-calibration" and data["port"] == sim.port
    assert [j["sign"] for j in data["joints"]] == [1, -1, 1]
    calibration = load_calibration(out)
    assert calibration.gripper_closure(1400) == pytest.approx(0.5)


def test_calibrate_leader_refuses_a_joint_that_did_not_turn_and_writes_nothing(sim, tmp_path: Path,
                                                                               monkeypatch, capsys):
    out = tmp_path / "leader.json"
    monkeypatch.setattr("sys.stdin", _EnterMovesTheArm(sim, [
        {1: 2048, 2: 2048, 3: 2048, 4: 1000}, {1: 3072, 2: 2100, 3: 3000, 4: 1800}]))
    code = dpl_main(["calibrate-leader", "--port", sim.port, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert err.count("\n") == 1 and "joint 'elbow' (id 2) turned +4.6 deg" in err


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d["joints"][1].pop("zero_ticks"), r"joints\[1\]\.zero_ticks is missing"),
    (lambda d: d["joints"][0].update(sign=2), r"joints\[0\]\.sign must be 1 or -1"),
    (lambda d: d["gripper"].update(closed_ticks=d["gripper"]["open_ticks"]), "open_ticks and closed_ticks are equal"),
    (lambda d: d.update(format="something"), "not a leader calibration"),
    (lambda d: d["gripper"].update(id=1), "motor ids repeat"),
])
def test_bad_calibration_file_is_one_error_naming_file_and_key(tmp_path: Path, edit, message: str):
    path = stack_calibration("/dev/null").save(tmp_path / "leader.json")
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    with pytest.raises(DeviceError, match=message) as error:
        make_device("leader", calibration=path)
    assert str(path) in str(error.value)


def test_missing_calibration_points_at_calibrate_leader(tmp_path: Path):
    with pytest.raises(DeviceError, match="run `dpl calibrate-leader --port PORT`"):
        make_device("leader", calibration=tmp_path / "none.json")


def test_a_baud_rate_the_sdk_cannot_set_is_a_one_line_error(sim):
    with pytest.raises(DeviceError, match=r"cannot open Dynamixel port .* at 1234 bit/s"):
        DynamixelBus(sim.port, [1], baudrate=1234).open()


def test_calibration_refuses_a_gripper_that_did_not_move(sim):
    poses = iter([{1: 2048, 2: 2048, 3: 2048, 4: 1500}, {1: 3072, 2: 1024, 3: 3072, 4: 1520}])
    with DynamixelBus(sim.port, [1, 2, 3, 4]) as bus:
        with pytest.raises(DeviceError, match=r"gripper \(id 4\) moved 20 ticks between open and closed"):
            calibrate(bus, "stack", STACK_JOINTS, lambda text: sim.set_positions(next(poses)))
