"""Recording with a person's devices end to end: keyboard and joystick through the recorder, viewer, dpl record."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from dpl_data.cli import main as dpl_main
from dpl_data.dataset import Dataset
from teleop.devices import make_device
from teleop.recorder import RecordConfig, record
from teleop.scenes import make_scene
from teleop.viewer import Viewer
from tests.pygame_env import flush_events, post_key, pygame
from tests.virtual_joystick import VirtualJoystick

RATE_HZ = 10.0  # the stack's demonstration rate


class ScriptedPerson(Viewer):
    """The real viewer, with a person who presses keys on cue: `plan` maps (attempt, state, frames) to a key.

    `attempt` counts the waiting phases (1 = the first episode attempt); `frames` is the
    HUD's count of frames recorded so far. A key pressed while the viewer draws reaches
    the recorder as that frame's event (and the keyboard before its next read).
    """

    def __init__(self, scene, plan: dict[tuple[int, str, int], int]) -> None:
        super().__init__(scene, list(scene.cameras), scale=2)
        self.plan, self.attempt, self.states = dict(plan), 0, []
        self._was_waiting = False

    def show(self, obs, hud):
        waiting = hud.state == "waiting"
        if waiting and not self._was_waiting:
            self.attempt += 1
        self._was_waiting = waiting
        self.states.append(hud.state)
        key = self.plan.pop((self.attempt, hud.state, hud.frame), None)
        if key is not None:
            post_key(key)
        return super().show(obs, hud)


def _episode(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as file:
        out = {name: file[name][()] for name in ("time", "obs/ee_pos", "action/ee_pos", "action/joints")}
        out["device"] = file.attrs["device"]
    return out


def test_keyboard_session_rerecords_then_saves_on_keys_and_records_the_held_key_motion(tmp_path: Path):
    flush_events()
    scene = make_scene("stack")
    person = ScriptedPerson(scene, {
        (1, "waiting", 0): pygame.K_SPACE,   # start
        (1, "recording", 3): pygame.K_r,     # re-record after 3 frames
        (2, "waiting", 0): pygame.K_SPACE,   # start again
        (2, "recording", 2): pygame.K_d,     # hold "right" after 2 frames ...
        (2, "recording", 7): pygame.K_n,     # ... and save after 7
    })
    config = RecordConfig(task="stack", dataset_dir=tmp_path / "stack", episodes=1, positions=("C",),
                          episode_time_s=3.0)
    keyboard = make_device("keyboard")
    try:
        report = record(config, keyboard, scene=scene, viewer=person)
    finally:
        person.close()
        scene.close()
    assert report.discarded == 1 and len(report.saved) == 1 and report.stopped_by == ""
    assert {"waiting", "recording", "discarded", "saved"} <= set(person.states)
    episode = _episode(report.saved[0])
    assert episode["device"] == "keyboard"
    assert len(episode["time"]) == 7
    step = np.diff(episode["action/ee_pos"][:, 1])
    # frames 0 and 1 hold the start; from frame 2 on, 0.10 m/s at 10 Hz = 1 cm a frame
    assert step.tolist() == pytest.approx([0.0] + [0.01] * 5, abs=1e-5)
    assert episode["obs/ee_pos"][-1, 1] - episode["obs/ee_pos"][0, 1] > 0.03  # the hand followed
    assert episode["action/joints"].shape == (7, 3)  # derived by IK from the end-effector command
    assert len(Dataset(tmp_path / "stack").episodes) == 1


def test_joystick_session_starts_on_its_button_and_records_the_stick_motion(tmp_path: Path):
    flush_events()
    pad = VirtualJoystick()
    try:
        pad.button(7, True)  # Start (joystick.toml), held until SDL polls it
        pad.axis(0, 1.0)     # full right
        config = RecordConfig(task="stack", dataset_dir=tmp_path / "stack", episodes=1, positions=("C",),
                              episode_time_s=1.0)
        report = record(config, make_device("joystick"))
    finally:
        pad.detach()
    episode = _episode(report.saved[0])
    assert episode["device"] == "joystick" and len(episode["time"]) == 10
    step = np.diff(episode["action/ee_pos"][:, 1])
    assert step.tolist() == pytest.approx([0.015] * 9, abs=1e-5)  # 0.15 m/s at full stick, 10 Hz
    assert report.lateness is not None  # a person's device keeps wall-clock deadlines


def test_dpl_record_with_the_keyboard_and_a_user_mapping(tmp_path: Path, monkeypatch, capsys):
    flush_events()
    monkeypatch.delenv("DISPLAY", raising=False)  # headless: the keyboard opens its own (dummy) window
    mapping = tmp_path / "fast.toml"
    mapping.write_text('speed_mps = 0.2\n[move]\nup = "i"\n')
    post_key(pygame.K_SPACE)
    post_key(pygame.K_i)
    code = dpl_main(["record", "--task", "stack", "--device", "keyboard", "--mapping", str(mapping),
                     "--episodes", "1", "--episode-time", "0.5", "--positions", "C", "--out", str(tmp_path / "ds")])
    out = capsys.readouterr()
    assert code == 0, out.err
    dataset = Dataset(tmp_path / "ds")
    episode = _episode(dataset.episode_path(dataset.episodes[0]))
    assert episode["device"] == "keyboard"
    assert np.diff(episode["action/ee_pos"][:, 2]).tolist() == pytest.approx([0.02] * 4, abs=1e-5)


def test_dpl_record_refuses_a_mapping_for_the_script(tmp_path: Path, capsys):
    code = dpl_main(["record", "--task", "stack", "--device", "script", "--mapping", "x.toml",
                     "--out", str(tmp_path / "ds")])
    assert code == 2 and "the script device takes none of --mapping" in capsys.readouterr().err
    assert not (tmp_path / "ds").exists()


def test_leader_session_records_the_follower_copying_the_leader(tmp_path: Path):
    from tests.dynamixel_sim import SimulatedDynamixelBus
    from tests.test_leader import stack_calibration

    flush_events()
    sim = SimulatedDynamixelBus({1: 2048 + 512, 2: 2048 - 1024, 3: 2048 - 512, 4: 1500})
    calibration = stack_calibration(sim.port).save(tmp_path / "leader.json")
    scene = make_scene("stack")
    person = ScriptedPerson(scene, {(1, "waiting", 0): pygame.K_SPACE})
    config = RecordConfig(task="stack", dataset_dir=tmp_path / "stack", episodes=1, positions=("C",),
                          episode_time_s=1.5)
    try:
        report = record(config, make_device("leader", calibration=calibration), scene=scene, viewer=person)
    finally:
        person.close()
        scene.close()
        sim.close()
    with h5py.File(report.saved[0], "r") as file:
        assert file.attrs["device"] == "leader"
        commanded, measured = file["action/joints"][()], file["obs/joints"][()]
    expected = [np.pi / 4, np.pi / 2, -np.pi / 4]  # the calibrated leader pose (see test_leader)
    assert commanded.shape == (15, 3) and np.allclose(commanded, expected, atol=1e-6)
    assert measured[-1].tolist() == pytest.approx(expected, abs=0.02)


def test_dpl_record_auto_picks_the_script_with_no_pad_and_no_display(tmp_path: Path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code = dpl_main(["record", "--task", "stack", "--episodes", "1", "--episode-time", "0.3",
                     "--out", str(tmp_path / "ds")])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "device auto: script (no joystick and no display, so the scripted expert)" in err


def test_dpl_record_auto_picks_a_connected_pad_and_records_with_it(tmp_path: Path, capsys):
    flush_events()
    pad = VirtualJoystick()
    try:
        pad.button(7, True)  # Start
        pad.axis(4, -1.0)    # right stick up: the hand rises
        code = dpl_main(["record", "--task", "stack", "--episodes", "1", "--episode-time", "0.5", "--headless",
                         "--out", str(tmp_path / "ds")])
    finally:
        pad.detach()
    err = capsys.readouterr().err
    assert code == 0, err
    assert "device auto: joystick ('Virtual Joystick' is connected)" in err
    dataset = Dataset(tmp_path / "ds")
    episode = _episode(dataset.episode_path(dataset.episodes[0]))
    assert episode["device"] == "joystick"
    assert np.diff(episode["action/ee_pos"][:, 2]).tolist() == pytest.approx([0.015] * 4, abs=1e-5)
