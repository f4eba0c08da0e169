"""pygame for tests: no window, no sound, joystick events without focus; posted key events and a drive loop."""

from __future__ import annotations

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ["SDL_AUDIODRIVER"] = "dummy"
os.environ["SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS"] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Mapping  # noqa: E402

import numpy as np  # noqa: E402

from teleop.devices.device import Device  # noqa: E402
from teleop.devices.pygame_events import pygame, shared_pump  # noqa: E402
from teleop.scenes.scene import Command, Scene  # noqa: E402


def post_key(key: int, down: bool = True) -> None:
    """Put a key press (or release) into pygame's queue, as SDL would."""
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN if down else pygame.KEYUP, key=key, mod=0, unicode="",
                                         scancode=0))


def drive(scene: Scene, device: Device, obs: Mapping[str, np.ndarray], ticks: int,
          rate_hz: float) -> tuple[dict[str, np.ndarray], list[Command]]:
    """Run the recorder's loop for `ticks`: read the device, command, advance one period, observe."""
    commands = []
    for _ in range(ticks):
        command = device.read(obs)
        if command is not None:
            scene.command(command)
            commands.append(command)
        scene.advance(1.0 / rate_hz)
        obs = scene.observe(images=False)
    return obs, commands


def flush_events() -> None:
    """Drop what earlier tests left in pygame's queue and the session queue."""
    shared_pump().take_session_events()
