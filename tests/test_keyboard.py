"""The keyboard device drives real scenes through posted pygame key events."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from teleop.devices import DeviceError, Event, make_device
from teleop.devices.ee_target import view_frame
from teleop.devices.keyboard import KeyboardDevice
from teleop.scenes import make_scene
from tests.pygame_env import drive, flush_events, post_key, pygame  # SDL dummy video, set before any display init

RATE_HZ = 10.0


@pytest.fixture
def keyboard(stack):
    flush_events()
    device = make_device("keyboard")
    device.connect(stack, RATE_HZ)
    yield device
    device.close()


def test_right_key_moves_the_stack_hand_right_on_screen_at_the_mapped_speed(stack, keyboard):
    obs = stack.reset("C", 0)
    keyboard.begin_episode(obs)
    start = obs["obs/ee_pos"].copy()
    post_key(pygame.K_d)
    obs, commands = drive(stack, keyboard, obs, 10, RATE_HZ)
    post_key(pygame.K_d, down=False)
    obs, _ = drive(stack, keyboard, obs, 10, RATE_HZ)
    moved = obs["obs/ee_pos"] - start
    # the head camera looks along -X, so screen right is +Y; 0.10 m/s for 1 s
    assert commands[-1].ee_pos[1] - start[1] == pytest.approx(0.10, abs=0.002)
    assert moved[1] == pytest.approx(0.10, abs=0.01)
    assert abs(moved[2]) < 0.01 and abs(obs["obs/ee_pos"][0]) < 1e-3  # stays in the Y-Z plane


def test_up_arrow_raises_and_down_arrow_lowers_the_stack_hand(stack, keyboard):
    obs = stack.reset("C", 0)
    keyboard.begin_episode(obs)
    start_z = float(obs["obs/ee_pos"][2])
    post_key(pygame.K_UP)
    obs, _ = drive(stack, keyboard, obs, 5, RATE_HZ)
    post_key(pygame.K_UP, down=False)
    obs, _ = drive(stack, keyboard, obs, 5, RATE_HZ)
    assert obs["obs/ee_pos"][2] - start_z == pytest.approx(0.05, abs=0.006)
    post_key(pygame.K_DOWN)
    obs, _ = drive(stack, keyboard, obs, 5, RATE_HZ)
    post_key(pygame.K_DOWN, down=False)
    obs, _ = drive(stack, keyboard, obs, 5, RATE_HZ)
    assert obs["obs/ee_pos"][2] - start_z == pytest.approx(0.0, abs=0.006)


def test_close_and_open_keys_drive_the_stack_fingers(stack, keyboard):
    obs = stack.reset("C", 0)
    keyboard.begin_episode(obs)
    post_key(pygame.K_c)
    obs, commands = drive(stack, keyboard, obs, 10, RATE_HZ)
    assert commands[0].gripper == 1.0 and obs["obs/gripper"][0] > 0.9  # nothing held: fully shut
    post_key(pygame.K_o)
    obs, commands = drive(stack, keyboard, obs, 10, RATE_HZ)
    assert commands[0].gripper == 0.0 and obs["obs/gripper"][0] < 0.05


def test_forward_key_moves_the_towel_hand_away_from_its_head_camera():
    flush_events()
    scene = make_scene("towel")
    with make_device("keyboard") as device:
        device.connect(scene, RATE_HZ)
        obs = scene.reset("C", 0)
        device.begin_episode(obs)
        start = obs["obs/ee_pos"].copy()
        post_key(pygame.K_w)
        obs, _ = drive(scene, device, obs, 5, RATE_HZ)
        post_key(pygame.K_w, down=False)
        obs, _ = drive(scene, device, obs, 5, RATE_HZ)
        forward = view_frame(scene).forward
    scene.close()
    moved = obs["obs/ee_pos"] - start
    # the stereo head looks out along +X towards the towel (its two cameras toe out symmetrically about it)
    assert forward[0] > 0.95 and forward[2] == 0.0
    # 5 ticks at 0.10 m/s = 5 cm along the view, nothing across it
    assert float(moved @ forward) == pytest.approx(0.05, abs=0.01)
    assert np.linalg.norm(moved - (moved @ forward) * forward) < 0.01


def test_session_keys_arrive_once_in_order(keyboard):
    for key in (pygame.K_SPACE, pygame.K_RIGHT, pygame.K_n, pygame.K_LEFT, pygame.K_r, pygame.K_ESCAPE, pygame.K_q):
        post_key(key)
    assert keyboard.events() == [Event.START, Event.SAVE, Event.SAVE, Event.RERECORD, Event.RERECORD,
                                 Event.STOP, Event.STOP]
    assert keyboard.events() == []


def test_user_mapping_changes_keys_and_speed(stack, tmp_path: Path):
    flush_events()
    mapping = tmp_path / "mine.toml"
    mapping.write_text('speed_mps = 0.2\n[move]\nright = "l"\n')
    with KeyboardDevice(mapping=mapping) as device:
        device.connect(stack, RATE_HZ)
        obs = stack.reset("C", 0)
        device.begin_episode(obs)
        start_y = float(obs["obs/ee_pos"][1])
        post_key(pygame.K_d)  # no longer bound: nothing moves
        _, commands = drive(stack, device, obs, 2, RATE_HZ)
        assert commands[-1].ee_pos[1] == pytest.approx(start_y)
        post_key(pygame.K_l)
        _, commands = drive(stack, device, obs, 2, RATE_HZ)
        assert commands[-1].ee_pos[1] - start_y == pytest.approx(0.04, abs=1e-6)


@pytest.mark.parametrize(("text", "message"), [
    ('[move]\nright = "no such key"\n', "move.right is not a key name"),
    ('[move]\njump = "j"\n', "unknown key 'move.jump'"),
    ("speed_mps = -1\n", "speed_mps must be a number in"),
    ('[gripper]\nclose = "d"\n', "move.right and gripper.close are bound to the same key"),
    ('[move]\nright = "space"\n', "move.right is a session key"),
    ("speed_mps = \n", "not valid TOML"),
])
def test_bad_mapping_file_is_one_error_naming_the_file_and_key(tmp_path: Path, text: str, message: str):
    mapping = tmp_path / "bad.toml"
    mapping.write_text(text)
    with pytest.raises(DeviceError, match=message) as error:
        KeyboardDevice(mapping=mapping)
    assert str(mapping) in str(error.value) and "\n" not in str(error.value)


def test_missing_mapping_file_is_a_device_error(tmp_path: Path):
    with pytest.raises(DeviceError, match="mapping file not found"):
        KeyboardDevice(mapping=tmp_path / "nope.toml")


def test_handover_hand_keeps_its_baton_and_moves_right_on_screen():
    flush_events()
    scene = make_scene("handover")
    with make_device("keyboard") as device:
        device.connect(scene, 50.0)
        obs = scene.reset("1", 0)
        device.begin_episode(obs)
        start = obs["obs/ee_pos"].copy()
        post_key(pygame.K_d)
        obs, commands = drive(scene, device, obs, 25, 50.0)
        post_key(pygame.K_d, down=False)
        obs, _ = drive(scene, device, obs, 15, 50.0)
        right = view_frame(scene).right
    scene.close()
    assert all(c.gripper == 1.0 for c in commands)  # it starts holding the baton and keeps holding it
    assert obs["obs/gripper"][0] > 0.5
    moved = obs["obs/ee_pos"] - start
    assert float(moved @ right) == pytest.approx(0.05, abs=0.01)  # 0.5 s at 0.10 m/s
    assert np.linalg.norm(moved - (moved @ right) * right) < 0.015
