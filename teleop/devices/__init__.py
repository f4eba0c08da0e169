"""Teleoperation devices: `make_device(name, **options)`; `DEVICE_NAMES` lists them.

Each device lives in its own module, imported on first use (pygame and the
Dynamixel SDK load only when their device is asked for).
"""

from __future__ import annotations

import importlib
from typing import Any

from teleop.devices.device import DEVICES, Device, DeviceError, Event, register, registered

# name -> module that registers it
_MODULES = {
    "keyboard": "teleop.devices.keyboard",
    "joystick": "teleop.devices.joystick",
    "leader": "teleop.devices.leader",
    "script": "teleop.devices.script",
}
DEVICE_NAMES: tuple[str, ...] = ("auto", *_MODULES)


def make_device(name: str, **options: Any) -> Device:
    """Build device `name` with its options (a mapping file, a port, ...); "auto" resolves first (auto.py)."""
    if name == "auto":
        from teleop.devices.auto import resolve_auto

        name = resolve_auto()
    loaders = {key: (lambda module=module: importlib.import_module(module)) for key, module in _MODULES.items()}
    return registered(name, loaders)(**options)


__all__ = ["DEVICES", "DEVICE_NAMES", "Device", "DeviceError", "Event", "make_device", "register"]
