"""The joystick device drives real scenes through SDL's virtual joystick."""

from __future__ import annotations

from pathlib import Path

import pytest

from teleop.devices import DeviceError, Event, make_device
from teleop.devices.ee_target import view_frame
from teleop.devices.joystick import JoystickDevice, deadzone_scale
from teleop.scenes import make_scene
from tests.pygame_env import drive, flush_events, pygame
from tests.virtual_joystick import VirtualJoystick

RATE_HZ = 10.0


@pytest.fixture(scope="module")
def pad():
    joystick = VirtualJoystick(axes=6, buttons=12)
    yield joystick
    joystick.detach()


@pytest.fixture
def device(pad, stack):
    for axis in range(6):
        pad.axis(axis, 0.0)
    flush_events()
    joystick = make_device("joystick")
    joystick.connect(stack, RATE_HZ)
    yield joystick
    joystick.close()


def test_virtual_pad_is_seen_by_pygame(pad):
    assert pygame.joystick.get_count() >= 1
    assert pygame.joystick.Joystick(pad.device_index).get_numaxes() == 6


def test_half_stick_moves_the_stack_hand_right_at_the_deadzone_scaled_speed(pad, stack, device):
    obs = stack.reset("C", 0)
    device.begin_episode(obs)
    start = obs["obs/ee_pos"].copy()
    pad.axis(0, 0.5)
    obs, commands = drive(stack, device, obs, 10, RATE_HZ)
    pad.axis(0, 0.0)
    obs, _ = drive(stack, device, obs, 10, RATE_HZ)
    speed = 0.15 * (0.5 - 0.15) / (1 - 0.15)  # joystick.toml: 0.15 m/s at full stick, deadzone 0.15
    assert commands[-1].ee_pos[1] - start[1] == pytest.approx(speed * 1.0, abs=0.002)  # 10 ticks of 0.1 s
    moved = obs["obs/ee_pos"] - start
    assert moved[1] == pytest.approx(speed, abs=0.01)
    assert abs(moved[2]) < 0.01


def test_stick_inside_the_deadzone_holds_the_target(pad, stack, device):
    obs = stack.reset("C", 0)
    device.begin_episode(obs)
    pad.axis(0, 0.1)
    pad.axis(4, -0.12)
    _, commands = drive(stack, device, obs, 5, RATE_HZ)
    assert commands[-1].ee_pos.tolist() == pytest.approx(obs["obs/ee_pos"].tolist(), abs=1e-6)


def test_right_stick_up_raises_the_towel_hand(pad):
    flush_events()
    scene = make_scene("towel")
    with make_device("joystick") as joystick:
        joystick.connect(scene, RATE_HZ)
        obs = scene.reset("C", 0)
        joystick.begin_episode(obs)
        start = obs["obs/ee_pos"].copy()
        pad.axis(4, -1.0)  # stick up reads negative; the mapping's sign -1 makes it "up"
        obs, _ = drive(scene, joystick, obs, 4, RATE_HZ)
        pad.axis(4, 0.0)
        obs, _ = drive(scene, joystick, obs, 6, RATE_HZ)
        frame = view_frame(scene)
    scene.close()
    moved = obs["obs/ee_pos"] - start
    assert frame.up.tolist() == [0.0, 0.0, 1.0]
    assert moved[2] == pytest.approx(0.15 * 0.4, abs=0.01)  # full stick for 0.4 s
    assert abs(moved[0]) < 0.01 and abs(moved[1]) < 0.01


def test_buttons_close_and_open_the_gripper(pad, stack, device):
    obs = stack.reset("C", 0)
    device.begin_episode(obs)
    pad.button(0, True)
    obs, commands = drive(stack, device, obs, 8, RATE_HZ)
    pad.button(0, False)
    assert commands[-1].gripper == 1.0 and obs["obs/gripper"][0] > 0.9
    pad.button(1, True)
    obs, commands = drive(stack, device, obs, 8, RATE_HZ)
    pad.button(1, False)
    assert commands[-1].gripper == 0.0 and obs["obs/gripper"][0] < 0.05


def test_session_buttons_raise_session_events_once(pad, device):
    events = []
    for button in (7, 5, 4, 6):  # joystick.toml: start, save, rerecord, stop
        pad.button(button, True)  # SDL sees a virtual button when it polls: one tick down, then up
        events += device.events()
        pad.button(button, False)
        events += device.events()
    assert events == [Event.START, Event.SAVE, Event.RERECORD, Event.STOP]
    assert device.events() == []


def test_trigger_axis_closes_the_gripper_as_far_as_it_is_pressed(pad, stack, tmp_path: Path):
    flush_events()
    mapping = tmp_path / "trigger.toml"
    mapping.write_text("[gripper]\ntrigger_axis = 5\n")
    with JoystickDevice(mapping=mapping) as joystick:
        joystick.connect(stack, RATE_HZ)
        obs = stack.reset("C", 0)
        joystick.begin_episode(obs)
        pad.axis(5, 0.0)  # half way between released (-1) and pressed (1)
        _, commands = drive(stack, joystick, obs, 1, RATE_HZ)
        assert commands[0].gripper == pytest.approx(0.5, abs=1e-3)
        pad.axis(5, 1.0)
        _, commands = drive(stack, joystick, obs, 1, RATE_HZ)
        assert commands[0].gripper == pytest.approx(1.0, abs=1e-4)  # 32767 of 32768


def test_deadzone_scale_is_continuous_and_reaches_full_scale():
    assert deadzone_scale(0.15, 0.15) == 0.0
    assert deadzone_scale(0.1500001, 0.15) == pytest.approx(0.0, abs=1e-5)
    assert deadzone_scale(-1.0, 0.15) == -1.0
    assert deadzone_scale(0.575, 0.15) == pytest.approx(0.5)


def test_missing_joystick_is_a_device_error(pad, stack):
    with pytest.raises(DeviceError, match="joystick 9 is not connected"):
        JoystickDevice(index=9).connect(stack, RATE_HZ)


def test_mapping_naming_an_axis_the_pad_lacks_is_refused(pad, stack, tmp_path: Path):
    mapping = tmp_path / "wide.toml"
    mapping.write_text("[axes.up]\naxis = 7\n")
    with pytest.raises(DeviceError, match=r"wide\.toml: uses axis 7.* has 6 axes"):
        JoystickDevice(mapping=mapping).connect(stack, RATE_HZ)


def test_mapping_binding_one_button_twice_is_refused(tmp_path: Path):
    mapping = tmp_path / "twice.toml"
    mapping.write_text("[session]\nstart = 0\n")
    with pytest.raises(DeviceError, match=r"twice\.toml: .* one button to two actions"):
        JoystickDevice(mapping=mapping)


def test_without_a_display_the_pad_still_gets_events_and_the_keyboard_says_why_not():
    import os
    import subprocess
    import sys

    script = (
        "from teleop.devices import DeviceError\n"
        "from teleop.devices.pygame_events import pygame, start_video\n"
        "try:\n    start_video()\nexcept DeviceError as error:\n    print('refused:', error)\n"
        "start_video(without_display=True)\n"
        "print('driver:', pygame.display.get_driver())\n"
    )
    env = {key: value for key, value in os.environ.items() if key not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["SDL_VIDEODRIVER"] = "x11"  # no X server to talk to: display init fails as on a server
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "refused: pygame has no video device" in done.stdout and "need a display" in done.stdout
    assert "driver: dummy" in done.stdout


def test_unplugging_the_pad_mid_session_is_a_device_error(pad, stack):
    flush_events()
    second = VirtualJoystick()
    joystick = JoystickDevice(index=second.device_index)
    joystick.connect(stack, RATE_HZ)
    obs = stack.reset("C", 0)
    joystick.begin_episode(obs)
    assert joystick.read(obs) is not None
    second.detach()
    with pytest.raises(DeviceError, match="was disconnected"):
        joystick.read(obs)
    joystick.close()
