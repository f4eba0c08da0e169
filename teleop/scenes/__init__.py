"""The task scenes: `make_scene(name, **params)` builds one; `SCENES` lists the names.

Scene modules load lazily, so importing this package costs no MJCF compile.
"""

from __future__ import annotations

import importlib
import os
from typing import Any

# Offscreen rendering by default; a user's own MUJOCO_GL (osmesa, glfw) wins.
os.environ.setdefault("MUJOCO_GL", "egl")

from dpl_data.errors import SceneError  # noqa: E402
from teleop.scenes.scene import CameraSpec, Command, Expert, Scene  # noqa: E402

# name -> "module:Class"
_REGISTRY = {
    "towel": "teleop.scenes.towel:TowelScene",
    "stack": "teleop.scenes.stack:StackScene",
    "handover": "teleop.scenes.handover:HandoverScene",
}
SCENES: tuple[str, ...] = tuple(_REGISTRY)


def scene_class(name: str) -> type[Scene]:
    """The class behind a scene name."""
    target = _REGISTRY.get(name)
    if target is None:
        raise SceneError(f"unknown scene {name!r}; scenes: {', '.join(SCENES)}")
    module_name, class_name = target.split(":")
    return getattr(importlib.import_module(module_name), class_name)


def make_scene(name: str, **params: Any) -> Scene:
    """Build the scene `name` with its keyword parameters (see each scene's docstring)."""
    return scene_class(name)(**params)


__all__ = ["SCENES", "CameraSpec", "Command", "Expert", "Scene", "make_scene", "scene_class"]
