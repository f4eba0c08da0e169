"""The device protocol every input shares: connect, begin_episode, read, events, close.

A device turns a person (keyboard, joystick, leader arm) or a script into one
`Command` per recorder tick. The recorder owns the clock: it calls `read` once
per tick at its fixed rate, and `events` once per tick for the session keys
(start, save, re-record, stop). Devices are found by name in `DEVICES`, filled
by the `register` decorator, never by an if/elif chain.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from enum import Enum
from typing import TYPE_CHECKING, ClassVar, TypeVar

import numpy as np

from dpl_data.errors import DplError

if TYPE_CHECKING:
    from teleop.scenes.scene import Command, Scene


class DeviceError(DplError):
    """A device is unknown, missing (no joystick, no port) or answered garbage."""


class Event(Enum):
    """Session events a device or the viewer can raise (keys as in LeRobot)."""

    START = "start"          # space: start recording the episode
    SAVE = "save"            # right arrow or n: keep this episode, go on
    RERECORD = "rerecord"    # left arrow or r: discard this episode, record it again
    STOP = "stop"            # Esc or q: keep what is finished, stop the session


class Device(ABC):
    """One input. Use as a context manager or call connect/close yourself.

    interactive: a person is at the controls; the recorder then keeps wall-clock
    deadlines and waits for START, where a script runs as fast as it can.
    """

    name: ClassVar[str] = ""
    interactive: ClassVar[bool] = True

    @abstractmethod
    def connect(self, scene: Scene, rate_hz: float) -> None:
        """Open the hardware and learn the scene (its plane or 3-D space, its joints); rate_hz: tick rate [Hz]."""

    def begin_episode(self, obs: Mapping[str, np.ndarray]) -> None:
        """Called after each scene reset with the first observation (targets start where the robot is)."""
        return None

    @abstractmethod
    def read(self, obs: Mapping[str, np.ndarray]) -> Command | None:
        """The command for this tick, or None to hold the last one."""

    def events(self) -> list[Event]:
        """Session events since the last call (default: none)."""
        return []

    def close(self) -> None:
        """Release the hardware; safe to call twice."""
        return None

    def __enter__(self) -> Device:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


DEVICES: dict[str, type[Device]] = {}
_D = TypeVar("_D", bound=type[Device])


def register(cls: _D) -> _D:
    """Class decorator: add a device to DEVICES under its `name`."""
    if not cls.name:
        raise TypeError(f"{cls.__name__} needs a name to be registered")
    DEVICES[cls.name] = cls
    return cls


def registered(name: str, loaders: Mapping[str, Callable[[], None]]) -> type[Device]:
    """The class of device `name`, importing its module on first use; DeviceError lists the choices."""
    if name not in DEVICES and name in loaders:
        loaders[name]()
    if name not in DEVICES:
        raise DeviceError(f"unknown device {name!r}; devices: {', '.join(sorted(loaders))}")
    return DEVICES[name]
