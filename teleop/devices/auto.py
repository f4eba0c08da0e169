"""`--device auto`: a connected joystick, else the keyboard when there is a display, else the script.

The caller prints the choice and its reason (`choose_device().reason`), so a
person who expected their pad knows at once that SDL did not see it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from typing import NamedTuple

HEADLESS_VIDEO_DRIVERS = ("dummy", "offscreen")


class AutoChoice(NamedTuple):
    device: str   # "joystick", "keyboard" or "script"
    reason: str   # one line for the person at the terminal


def display_available(env: Mapping[str, str] | None = None) -> bool:
    """Whether a window could be shown: X11 or Wayland on Linux (always on macOS and Windows), and SDL not headless."""
    env = os.environ if env is None else env
    if env.get("SDL_VIDEODRIVER", "").lower() in HEADLESS_VIDEO_DRIVERS:
        return False
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def connected_joysticks() -> list[str]:
    """Names of the joysticks SDL sees now."""
    from teleop.devices.pygame_events import pygame

    pygame.joystick.init()
    if pygame.display.get_init():
        pygame.event.pump()  # hot-plugged pads register on a pump
    return [pygame.joystick.Joystick(k).get_name() for k in range(pygame.joystick.get_count())]


def choose_device(env: Mapping[str, str] | None = None) -> AutoChoice:
    """The device `--device auto` means here and now, with the reason."""
    pads = connected_joysticks()
    if pads:
        return AutoChoice("joystick", f"{pads[0]!r} is connected")
    if display_available(env):
        return AutoChoice("keyboard", "no joystick, and a display for its window")
    return AutoChoice("script", "no joystick and no display, so the scripted expert")


def resolve_auto(env: Mapping[str, str] | None = None) -> str:
    """"joystick", "keyboard" or "script" (see `choose_device` for the reason)."""
    return choose_device(env).device
