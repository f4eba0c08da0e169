"""Mapping files: which key, stick or button does what, and how fast (TOML).

The shipped defaults live in `teleop/devices/mappings/<device>.toml` and are
also the schema: a user's `--mapping FILE` may set any key the default has
(and may leave any out, keeping the default), but an unknown key, a wrong type
or a value out of range is a one-line DeviceError naming the file and the key.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping as MappingABC
from pathlib import Path
from typing import Any

from teleop.devices.device import DeviceError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

MAPPINGS_DIR = Path(__file__).parent / "mappings"


def default_mapping_path(device: str) -> Path:
    """The shipped mapping of `device` ("keyboard", "joystick")."""
    return MAPPINGS_DIR / f"{device}.toml"


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise DeviceError(f"{path}: mapping file not found") from None
    except OSError as error:
        raise DeviceError(f"{path}: cannot read mapping file ({error.strerror})") from None
    except tomllib.TOMLDecodeError as error:
        raise DeviceError(f"{path}: not valid TOML ({error})") from None


def _flatten(table: MappingABC[str, Any], prefix: str = "") -> dict[str, Any]:
    """{'move.right': 'd', ...}: dotted keys down to the values (inline tables count as tables)."""
    flat: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, dotted + "."))
        else:
            flat[dotted] = value
    return flat


class DeviceMapping:
    """A device's mapping: the defaults overlaid with a user's file, read through checked getters."""

    def __init__(self, device: str, path: str | Path | None = None) -> None:
        defaults = _flatten(_read_toml(default_mapping_path(device)))
        self.source = Path(path) if path is not None else default_mapping_path(device)
        self._values = dict(defaults)
        if path is not None:
            for key, value in _flatten(_read_toml(self.source)).items():
                if key not in defaults:
                    raise DeviceError(f"{self.source}: unknown key {key!r} in a {device} mapping; "
                                      f"keys: {', '.join(sorted(defaults))}")
                self._values[key] = value

    def _fail(self, key: str, problem: str) -> DeviceError:
        return DeviceError(f"{self.source}: {key} {problem}, got {self._values[key]!r}")

    def number(self, key: str, low: float, high: float) -> float:
        """A number in [low, high]."""
        value = self._values[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
            raise self._fail(key, f"must be a number in [{low:g}, {high:g}]")
        return float(value)

    def integer(self, key: str, low: int, high: int) -> int:
        """A whole number in [low, high] (an axis, a button)."""
        value = self._values[key]
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self._fail(key, f"must be a whole number in [{low}, {high}]")
        return value

    def sign(self, key: str) -> float:
        """+1 or -1."""
        value = self._values[key]
        if isinstance(value, bool) or value not in (1, -1):
            raise self._fail(key, "must be 1 or -1")
        return float(value)

    def string(self, key: str) -> str:
        value = self._values[key]
        if not isinstance(value, str) or not value:
            raise self._fail(key, "must be a non-empty string")
        return value

    def key_code(self, key: str) -> int:
        """A pygame key code from a key name ('a', 'up', 'left shift')."""
        from teleop.devices.pygame_events import SESSION_KEYS, pygame, start_video

        start_video()  # key names resolve only once SDL's video is up
        name = self.string(key)
        try:
            code = pygame.key.key_code(name)
        except ValueError:
            raise self._fail(key, "is not a key name pygame knows (e.g. 'a', 'up', 'page down')") from None
        if code in SESSION_KEYS:
            raise self._fail(key, "is a session key (space, n, r, q, Esc, left or right arrow)")
        return code

    def keys(self, prefix: str) -> list[str]:
        """The dotted keys under `prefix.`, in file order."""
        return [key for key in self._values if key.startswith(prefix + ".")]
