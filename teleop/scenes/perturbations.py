"""The perturbations every scene offers (background, lighting, visual noise; move_object and obstacle
per scene), and the run-time geom changes they need; a reset restores the compiled model.

`Perturbations` is a mixin of `Scene`: it needs `self.model`, `self.name`,
`self.seed` and `self.backdrop_geoms`, and `Scene` calls `_keep_compiled()`
once and `_restore_compiled()` at every reset.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from dpl_data.errors import SceneError

PERTURBATIONS = ("move_object", "background", "lighting", "visual_noise", "obstacle")


@dataclass
class _VisualState:
    noise_std: float = 0.0
    noise_rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))


class Perturbations:
    """Named perturbations and the model edits behind them (see the module docstring)."""

    model: mujoco.MjModel
    name: str
    seed: int
    backdrop_geoms: tuple[str, ...]

    def _keep_compiled(self) -> None:
        """Remember what perturbations change, as compiled."""
        m = self.model
        self._visual = _VisualState()
        self._light_diffuse = m.light_diffuse.copy()
        self._light_ambient = m.light_ambient.copy()
        self._geom_rgba = m.geom_rgba.copy()
        self._geom_matid = m.geom_matid.copy()
        self._contact_flags = [array.copy() for array in self._contact_arrays()]
        self._perturbers: dict[str, Callable[..., None]] = {
            "background": self.set_background,
            "lighting": self.set_lighting,
            "visual_noise": self.set_visual_noise,
            "move_object": self.move_object,
            "obstacle": self.add_obstacle,
        }

    def _restore_compiled(self) -> None:
        """Undo every perturbation (at reset)."""
        m = self.model
        m.light_diffuse[:] = self._light_diffuse
        m.light_ambient[:] = self._light_ambient
        m.geom_rgba[:] = self._geom_rgba
        m.geom_matid[:] = self._geom_matid
        for array, compiled in zip(self._contact_arrays(), self._contact_flags, strict=True):
            array[:] = compiled
        self._visual = _VisualState()

    def _add_visual_noise(self, image: np.ndarray) -> np.ndarray:
        """The rendered image with the Gaussian pixel noise set by `set_visual_noise` (if any)."""
        if self._visual.noise_std <= 0:
            return image
        noise = self._visual.noise_rng.normal(0.0, self._visual.noise_std, image.shape)
        return np.clip(image.astype(np.float32) + noise, 0, 255).astype(np.uint8)

    # --- perturbations ------------------------------------------------------------

    def perturb(self, kind: str, **params: Any) -> None:
        """Apply a named perturbation: one of PERTURBATIONS."""
        handler = self._perturbers.get(kind)
        if handler is None:
            raise SceneError(f"{self.name}: unknown perturbation {kind!r}; choose from {', '.join(PERTURBATIONS)}")
        handler(**params)

    def set_background(self, rgb: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Recolour the backdrop (black as in paper 000's robustness test)."""
        rgb = np.asarray(rgb, dtype=np.float32)
        if rgb.shape != (3,) or np.any(rgb < 0) or np.any(rgb > 1):
            raise SceneError(f"{self.name}: background rgb must be 3 values in [0, 1], got {rgb.tolist()}")
        for name in self.backdrop_geoms:
            geom_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, name)
            if geom_id < 0:
                raise SceneError(f"{self.name}: backdrop geom {name!r} is not in the model")
            self.model.geom_rgba[geom_id, :3] = rgb
            self.model.geom_matid[geom_id] = -1

    def set_lighting(self, scale: float = 0.5) -> None:
        """Scale every light's diffuse and ambient colour (1 = as built)."""
        if not np.isfinite(scale) or scale < 0:
            raise SceneError(f"{self.name}: lighting scale must be >= 0, got {scale}")
        self.model.light_diffuse[:] = np.clip(self._light_diffuse * scale, 0, 1)
        self.model.light_ambient[:] = np.clip(self._light_ambient * scale, 0, 1)

    def set_visual_noise(self, std: float = 10.0, seed: int | None = None) -> None:
        """Gaussian pixel noise of `std` grey levels added to every rendered frame."""
        if not np.isfinite(std) or std < 0:
            raise SceneError(f"{self.name}: visual noise std must be >= 0, got {std}")
        self._visual = _VisualState(std, np.random.default_rng(self.seed if seed is None else seed))

    def move_object(self, **params: Any) -> None:
        """Move the task object mid-episode (scene-specific parameters)."""
        raise SceneError(f"{self.name}: move_object is not offered by this scene")

    def add_obstacle(self, **params: Any) -> None:
        """Put an obstacle into the workspace (scene-specific parameters)."""
        raise SceneError(f"{self.name}: obstacle is not offered by this scene")

    # --- changing geoms at run time (the model cannot gain geoms without recompiling) ---

    def _contact_arrays(self) -> tuple[np.ndarray, ...]:
        m = self.model
        return m.geom_contype, m.geom_conaffinity, m.body_contype, m.body_conaffinity

    def _set_collisions(self, geom: int, contype: int, conaffinity: int) -> None:
        """Switch a geom's contacts; reset restores the compiled flags.

        The broad phase filters bodies by the union of their geoms' flags, which
        the compiler stored per body, so the body's flags follow.
        """
        m = self.model
        m.geom_contype[geom], m.geom_conaffinity[geom] = contype, conaffinity
        body = m.geom_bodyid[geom]
        geoms = np.flatnonzero(m.geom_bodyid == body)
        m.body_contype[body] = np.bitwise_or.reduce(m.geom_contype[geoms])
        m.body_conaffinity[body] = np.bitwise_or.reduce(m.geom_conaffinity[geoms])

    def _resize_box(self, geom: int, half_size: np.ndarray) -> None:
        """Give a box geom new half sizes [m] with the bounds the broad phase uses.

        A body holding only this geom also gets its bounding-volume root updated.
        """
        m = self.model
        m.geom_size[geom] = half_size
        m.geom_rbound[geom] = float(np.linalg.norm(half_size))
        m.geom_aabb[geom] = np.concatenate([np.zeros(3), half_size])
        body = m.geom_bodyid[geom]
        if m.body_geomnum[body] == 1 and m.body_bvhadr[body] >= 0:
            m.bvh_aabb[m.body_bvhadr[body]] = m.geom_aabb[geom]
