"""`--device auto` picks a connected joystick, else the keyboard with a display, else the script."""

from __future__ import annotations

from teleop.devices.auto import choose_device, display_available, resolve_auto
from tests.pygame_env import pygame
from tests.virtual_joystick import VirtualJoystick

DESKTOP = {"DISPLAY": ":0"}
SERVER: dict[str, str] = {}


def test_a_connected_joystick_wins_even_without_a_display():
    pad = VirtualJoystick()
    try:
        choice = choose_device(SERVER)
        assert choice.device == "joystick" and "Virtual" in choice.reason
    finally:
        pad.detach()


def test_without_a_joystick_a_display_means_the_keyboard_and_none_means_the_script():
    pygame.event.pump()
    assert pygame.joystick.get_count() == 0
    assert resolve_auto(DESKTOP) == "keyboard"
    assert resolve_auto({"WAYLAND_DISPLAY": "wayland-0"}) == "keyboard"
    assert resolve_auto(SERVER) == "script"


def test_sdl_dummy_video_counts_as_no_display():
    assert not display_available({"DISPLAY": ":0", "SDL_VIDEODRIVER": "dummy"})
    assert display_available({"DISPLAY": ":0", "SDL_VIDEODRIVER": "x11"})


def test_make_device_auto_builds_what_auto_resolves_to(monkeypatch):
    from teleop.devices import make_device

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert make_device("auto").name == "script"
