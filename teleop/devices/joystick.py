"""A gamepad: sticks move the hand (speed scaled by deflection past a deadzone), buttons work the gripper.

Axes, buttons, speed and deadzone come from the mapping file
(`teleop/devices/mappings/joystick.toml`, or `mapping=` a user's own). Stick
positions are read from SDL's joystick state each tick; button presses come
from the shared event pump, so the session buttons (start, save, re-record,
stop) reach the recorder once, like the session keys.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from teleop.devices.device import DeviceError, Event, register
from teleop.devices.ee_target import HandSteeringDevice
from teleop.devices.mapping import DeviceMapping
from teleop.devices.pygame_events import pygame, shared_pump

if TYPE_CHECKING:
    from teleop.scenes.scene import Command, Scene

AXES = ("right", "forward", "up")  # components of the view frame, in order
SESSION_BUTTONS = {"start": Event.START, "save": Event.SAVE, "rerecord": Event.RERECORD, "stop": Event.STOP}
MAX_INDEX = 63


def deadzone_scale(value: float, deadzone: float) -> float:
    """A stick reading in [-1, 1] with |value| < deadzone set to 0 and the rest stretched back to [-1, 1].

    Stretching keeps the speed continuous at the deadzone's edge and full at full stick.
    """
    magnitude = abs(value)
    if magnitude <= deadzone:
        return 0.0
    return float(np.sign(value) * min(1.0, (magnitude - deadzone) / (1.0 - deadzone)))


@register
class JoystickDevice(HandSteeringDevice):
    """Moves the end-effector along the view's right/forward/up; see the module docstring."""

    name = "joystick"
    interactive = True

    def __init__(self, mapping: str | Path | None = None, index: int | None = None) -> None:
        super().__init__()
        table = DeviceMapping("joystick", mapping)
        self.source = table.source
        self.index = table.integer("index", 0, MAX_INDEX) if index is None else int(index)
        self.speed_mps = table.number("speed_mps", 0.001, 2.0)
        self.deadzone = table.number("deadzone", 0.0, 0.9)
        self.max_lead_m = table.number("max_lead_m", 0.001, 1.0)
        self.axes = [(table.integer(f"axes.{name}.axis", 0, MAX_INDEX), table.sign(f"axes.{name}.sign"))
                     for name in AXES]
        self.close_button = table.integer("gripper.close_button", 0, MAX_INDEX)
        self.open_button = table.integer("gripper.open_button", 0, MAX_INDEX)
        self.trigger_axis = table.integer("gripper.trigger_axis", -1, MAX_INDEX)
        self.session_buttons = {table.integer(f"session.{key}", 0, MAX_INDEX): event
                                for key, event in SESSION_BUTTONS.items()}
        buttons = [self.close_button, self.open_button, *self.session_buttons]
        if len(set(buttons)) != len(buttons) or len(self.session_buttons) != len(SESSION_BUTTONS):
            raise DeviceError(f"{self.source}: [gripper] and [session] bind one button to two actions")
        self._joystick = None

    def connect(self, scene: Scene, rate_hz: float) -> None:
        self._attach(scene, rate_hz, shared_pump().subscribe(without_display=True))
        pygame.joystick.init()
        count = pygame.joystick.get_count()
        if self.index >= count:
            raise DeviceError(f"joystick {self.index} is not connected (SDL sees {count} joystick(s)); "
                              "plug one in or use --device keyboard")
        self._joystick = pygame.joystick.Joystick(self.index)
        axes, buttons = self._joystick.get_numaxes(), self._joystick.get_numbuttons()
        used_axes = [axis for axis, _ in self.axes] + ([self.trigger_axis] if self.trigger_axis >= 0 else [])
        if max(used_axes) >= axes or max(self.close_button, self.open_button, *self.session_buttons) >= buttons:
            raise DeviceError(f"{self.source}: uses axis {max(used_axes)} or button "
                              f"{max(self.close_button, self.open_button, *self.session_buttons)}, but "
                              f"{self._joystick.get_name()!r} has {axes} axes and {buttons} buttons")

    def _poll(self) -> None:
        """Handle this pad's button presses since the last poll; stick state is read separately."""
        if self._subscription is None or self._joystick is None:
            raise RuntimeError("joystick: connect() comes before read() and events()")
        ours = self._joystick.get_instance_id()
        for event in self._subscription.drain():
            if event.type == pygame.JOYDEVICEREMOVED and event.instance_id == ours:
                raise DeviceError(f"joystick {self._joystick.get_name()!r} was disconnected")
            if event.type != pygame.JOYBUTTONDOWN or event.instance_id != ours:
                continue
            if event.button == self.close_button:
                self._gripper = 1.0
            elif event.button == self.open_button:
                self._gripper = 0.0
            elif event.button in self.session_buttons:
                shared_pump().post_session(self.session_buttons[event.button])

    def velocity(self) -> np.ndarray:
        """(right, forward, up) [m/s] of the sticks now."""
        return np.array([sign * deadzone_scale(self._joystick.get_axis(axis), self.deadzone) * self.speed_mps
                         for axis, sign in self.axes])

    def read(self, obs: Mapping[str, np.ndarray]) -> Command | None:
        self._poll()
        if self._target is None:
            raise RuntimeError("joystick: begin_episode() comes before read()")
        if self.trigger_axis >= 0:
            self._gripper = float(np.clip((self._joystick.get_axis(self.trigger_axis) + 1.0) / 2.0, 0.0, 1.0))
        return self._command(obs)

    def events(self) -> list[Event]:
        self._poll()
        return super().events()

    def close(self) -> None:
        super().close()
        self._joystick = None
