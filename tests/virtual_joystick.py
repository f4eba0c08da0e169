"""A joystick that SDL itself believes in: `SDL_JoystickAttachVirtual` on pygame's bundled SDL2, via ctypes.

The library is the very one pygame loaded (same file, so dlopen hands back the
same instance): the virtual pad shows up in `pygame.joystick`, and its axes and
buttons reach pygame's event queue like a real pad's.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

from tests.pygame_env import pygame

SDL_JOYSTICK_TYPE_UNKNOWN = 0  # plain joystick: every axis rests at 0 (a game controller's triggers rest at -1)
AXIS_MAX = 32767


def bundled_sdl() -> ctypes.CDLL:
    """pygame's own libSDL2 (from the wheel's pygame.libs folder, or the system's if pygame was built on it)."""
    package = Path(pygame.__file__).parent
    candidates = sorted(package.parent.glob("pygame.libs/libSDL2-2*.so*")) + sorted(package.glob("**/libSDL2-2*.so*"))
    library = ctypes.CDLL(str(candidates[0]) if candidates else "libSDL2-2.0.so.0")
    library.SDL_JoystickAttachVirtual.restype = ctypes.c_int
    library.SDL_JoystickAttachVirtual.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int]
    library.SDL_JoystickDetachVirtual.argtypes = [ctypes.c_int]
    library.SDL_JoystickOpen.restype = ctypes.c_void_p
    library.SDL_JoystickOpen.argtypes = [ctypes.c_int]
    library.SDL_JoystickClose.argtypes = [ctypes.c_void_p]
    library.SDL_JoystickSetVirtualAxis.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int16]
    library.SDL_JoystickSetVirtualButton.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
    library.SDL_GetError.restype = ctypes.c_char_p
    return library


class VirtualJoystick:
    """Attach on construction; `axis(i, value)` with value in [-1, 1], `button(i, pressed)`; `detach()` removes it."""

    def __init__(self, axes: int = 6, buttons: int = 12) -> None:
        pygame.display.init()
        pygame.joystick.init()
        self._sdl = bundled_sdl()
        self.device_index = self._sdl.SDL_JoystickAttachVirtual(SDL_JOYSTICK_TYPE_UNKNOWN, axes, buttons, 0)
        if self.device_index < 0:
            raise RuntimeError(f"SDL_JoystickAttachVirtual failed: {self._sdl.SDL_GetError().decode()}")
        self._handle = self._sdl.SDL_JoystickOpen(self.device_index)
        if not self._handle:
            raise RuntimeError(f"SDL_JoystickOpen failed: {self._sdl.SDL_GetError().decode()}")

    def axis(self, axis: int, value: float) -> None:
        if self._sdl.SDL_JoystickSetVirtualAxis(self._handle, axis, int(round(value * AXIS_MAX))) != 0:
            raise RuntimeError(self._sdl.SDL_GetError().decode())

    def button(self, button: int, pressed: bool = True) -> None:
        if self._sdl.SDL_JoystickSetVirtualButton(self._handle, button, int(pressed)) != 0:
            raise RuntimeError(self._sdl.SDL_GetError().decode())

    def detach(self) -> None:
        if self._handle:
            self._sdl.SDL_JoystickClose(self._handle)
            self._handle = None
            self._sdl.SDL_JoystickDetachVirtual(self.device_index)
            pygame.event.pump()  # let SDL post the removal
