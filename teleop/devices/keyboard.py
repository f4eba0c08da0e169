"""The keyboard: held keys move the hand at a set speed, two keys open and close the gripper.

Keys come from the mapping file (`teleop/devices/mappings/keyboard.toml`, or
`mapping=` a user's own). Held keys are tracked from pygame's key-down and
key-up events (not `pygame.key.get_pressed()`, which posted events in tests
never touch). Key presses only reach a pygame window with focus: the viewer's,
or with `--headless` a small window of the keyboard's own.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from teleop.devices.device import DeviceError, register
from teleop.devices.ee_target import HandSteeringDevice
from teleop.devices.mapping import DeviceMapping
from teleop.devices.pygame_events import pygame, shared_pump

if TYPE_CHECKING:
    from teleop.scenes.scene import Command, Scene

# direction -> (component of (right, forward, up), sign)
DIRECTIONS = {"right": (0, 1.0), "left": (0, -1.0), "forward": (1, 1.0), "back": (1, -1.0),
              "up": (2, 1.0), "down": (2, -1.0)}
FOCUS_WINDOW_SIZE = (360, 40)  # (W, H) px of the keyboard's own window when no viewer is open


@register
class KeyboardDevice(HandSteeringDevice):
    """Moves the end-effector in the view's right/forward/up at `speed_mps` while keys are held."""

    name = "keyboard"
    interactive = True

    def __init__(self, mapping: str | Path | None = None) -> None:
        super().__init__()
        table = DeviceMapping("keyboard", mapping)
        self.speed_mps = table.number("speed_mps", 0.001, 2.0)
        self.max_lead_m = table.number("max_lead_m", 0.001, 1.0)
        codes = {binding: table.key_code(binding)
                 for binding in [f"move.{d}" for d in DIRECTIONS] + ["gripper.close", "gripper.open"]}
        values = list(codes.values())
        twice = [binding for binding, code in codes.items() if values.count(code) > 1]
        if twice:
            raise DeviceError(f"{table.source}: {' and '.join(twice)} are bound to the same key")
        self.move_keys = {codes[f"move.{d}"]: d for d in DIRECTIONS}
        self.close_key, self.open_key = codes["gripper.close"], codes["gripper.open"]
        self._held: set[int] = set()

    def connect(self, scene: Scene, rate_hz: float) -> None:
        self._attach(scene, rate_hz, shared_pump().subscribe())
        if pygame.display.get_surface() is None:  # no viewer: a small window of our own to receive keys
            window = pygame.display.set_mode(FOCUS_WINDOW_SIZE)
            pygame.display.set_caption("dpl keyboard")
            pygame.font.init()
            text = pygame.font.Font(None, 22).render("keys go to this window: space starts", True, (230, 230, 230))
            window.blit(text, (10, 12))
            pygame.display.flip()

    def begin_episode(self, obs: Mapping[str, np.ndarray]) -> None:
        super().begin_episode(obs)
        self._held.clear()

    def _update_keys(self) -> None:
        for event in self._subscription.drain():
            if event.type == pygame.KEYDOWN:
                self._held.add(event.key)
                if event.key == self.close_key:
                    self._gripper = 1.0
                elif event.key == self.open_key:
                    self._gripper = 0.0
            elif event.type == pygame.KEYUP:
                self._held.discard(event.key)

    def velocity(self) -> np.ndarray:
        """(right, forward, up) [m/s] of the keys held now."""
        velocity = np.zeros(3)
        for key in self._held:
            direction = self.move_keys.get(key)
            if direction is not None:
                component, sign = DIRECTIONS[direction]
                velocity[component] += sign * self.speed_mps
        return velocity

    def read(self, obs: Mapping[str, np.ndarray]) -> Command | None:
        if self._subscription is None or self._target is None:
            raise RuntimeError("keyboard: connect() and begin_episode() come before read()")
        self._update_keys()
        return self._command(obs)
