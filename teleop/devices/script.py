"""The script device: the scene's own expert as a device, for recording with no person at the controls.

It keeps its own tick count, so the expert sees the command time k / rate
(not the physics clock) and demonstrates the same motion at any `--hz`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from teleop.devices.device import Device, DeviceError, register

if TYPE_CHECKING:
    from teleop.scenes.scene import Command, Expert, Scene


@register
class ScriptDevice(Device):
    """Wraps `scene.expert()`: a fresh expert for every episode, after each reset."""

    name = "script"
    interactive = False

    def __init__(self) -> None:
        self._scene: Scene | None = None
        self._rate_hz = 0.0
        self._expert: Expert | None = None
        self._tick = 0

    def connect(self, scene: Scene, rate_hz: float) -> None:
        if not np.isfinite(rate_hz) or rate_hz <= 0:
            raise DeviceError(f"script: the tick rate must be > 0 Hz, got {rate_hz}")
        self._scene, self._rate_hz = scene, float(rate_hz)

    def begin_episode(self, obs: Mapping[str, np.ndarray]) -> None:
        if self._scene is None:
            raise DeviceError("script: begin_episode before connect")
        self._expert = self._scene.expert()
        self._tick = 0

    @property
    def episode_time_s(self) -> float:
        """How long this episode's demonstration lasts [s] (the expert's plan)."""
        if self._expert is None:
            raise DeviceError("script: no episode begun")
        return float(self._expert.duration_s)

    def read(self, obs: Mapping[str, np.ndarray]) -> Command | None:
        if self._expert is None:
            raise DeviceError("script: read before begin_episode")
        command = self._expert.act(obs, self._tick / self._rate_hz)
        self._tick += 1
        return command

    def close(self) -> None:
        self._expert = None
