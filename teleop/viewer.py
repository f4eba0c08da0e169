"""The recording window: the recorded cameras scaled up, an overview camera, and a HUD.

    viewer = Viewer(scene, cameras=["head"], scale=4)
    events = viewer.show(obs, Hud(episode=1, episodes=5, time_s=2.4, state="recording",
                                  device="keyboard", missed_deadlines=0, successes=0))

The cameras are drawn with nearest-neighbour scaling, so a person sees the very
pixels the model will train on (65 x 40 for the stack). The overview is an MJCF
camera named "overview" (every scene has one) rendered at `OVERVIEW_HW`. It
costs more than the recorded cameras, so it is re-rendered at most
`OVERVIEW_MAX_HZ` times a second, and only once a second while one render takes
more than half the interval between `show` calls (the recorder's tick): a 50 Hz
session then misses at most one deadline a second for it. `show` returns the session keys (space,
right arrow or n, left arrow or r, Esc or q) from the shared event pump.

Under `SDL_VIDEODRIVER=dummy` pygame draws into an off-screen surface, so
`save(path)` makes a screenshot anywhere; `python -m teleop.viewer docs/viewer.png`
writes the README's from a stack episode.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from dpl_data.errors import DplError
from teleop.devices.device import DeviceError, Event
from teleop.devices.pygame_events import pygame, shared_pump, start_video

if TYPE_CHECKING:
    from teleop.scenes.scene import Scene

OVERVIEW_CAMERA = "overview"
OVERVIEW_HW = (270, 360)  # (H, W) px; software GL pays per pixel, and this is for glancing at
OVERVIEW_MAX_HZ = 5.0  # re-renders per second of wall time at most
OVERVIEW_SLOW_GAP_S = 1.0  # ... and one per second while a render costs over half a tick
HUD_HEIGHT_PX = 112
MARGIN_PX = 8
BACKGROUND = (24, 26, 30)
TEXT = (230, 230, 230)
DIM = (150, 150, 150)
STATE_COLOURS = {"waiting": (240, 200, 60), "recording": (230, 60, 50), "saved": (80, 200, 110),
                 "discarded": (160, 160, 160), "stopped": (160, 160, 160)}
KEY_HELP = "keys: space start    right arrow / n save    left arrow / r re-record    Esc / q stop"


class ViewerError(DplError):
    """The viewer cannot open a window or was asked for a camera the scene lacks."""


@dataclass
class Hud:
    """What the HUD shows: episode k of N, time [s], recording state, device, missed deadlines, successes."""

    episode: int
    episodes: int
    time_s: float
    state: str  # "waiting" | "recording" | "saved" | "discarded" | "stopped"
    device: str
    missed_deadlines: int
    successes: int


def _surface(image: np.ndarray, scale: int) -> pygame.Surface:
    """An RGB uint8 (H, W, 3) image as a surface `scale` times larger, pixels kept square and sharp."""
    image = np.ascontiguousarray(image, dtype=np.uint8)
    height, width = image.shape[:2]
    surface = pygame.image.frombuffer(image.tobytes(), (width, height), "RGB")
    return pygame.transform.scale(surface, (width * scale, height * scale)) if scale != 1 else surface.copy()


class Viewer:
    """A pygame window for a recording session; see the module docstring."""

    def __init__(self, scene: Scene, cameras: Sequence[str], scale: int = 4, overview: str | None = None) -> None:
        if not isinstance(scale, int) or not 1 <= scale <= 16:
            raise ViewerError(f"viewer scale must be a whole number 1..16, got {scale!r}")
        self.scene, self.cameras, self.scale = scene, list(cameras), scale
        known = scene.cameras
        for camera in self.cameras:
            if camera not in known:
                raise ViewerError(f"{scene.name}: no recorded camera {camera!r}; cameras: {', '.join(known)}")
        model = scene.model
        name = OVERVIEW_CAMERA if overview is None else overview
        self.overview = name if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) >= 0 else None
        if overview is not None and self.overview is None:
            raise ViewerError(f"{scene.name}: the model has no camera {overview!r} for the overview")
        self._panel_sizes = [(known[c].store[1] * scale, known[c].store[0] * scale) for c in self.cameras]
        cameras_w = sum(w for w, _ in self._panel_sizes) + MARGIN_PX * max(len(self.cameras) - 1, 0)
        cameras_h = max((h for _, h in self._panel_sizes), default=0)
        overview_w, overview_h = (OVERVIEW_HW[1], OVERVIEW_HW[0]) if self.overview else (0, 0)
        pygame.font.init()
        self._font = pygame.font.Font(None, 26)
        self._small = pygame.font.Font(None, 20)
        hud_w = max(self._small.size(KEY_HELP)[0], self._font.size("device keyboard    missed deadlines 000    "
                                                                   "successes 000")[0])
        self.size = (MARGIN_PX * 3 + max(cameras_w, hud_w) + overview_w,
                     MARGIN_PX * 2 + max(cameras_h + MARGIN_PX + HUD_HEIGHT_PX, overview_h))
        try:
            start_video()
            self.window = pygame.display.set_mode(self.size)
        except (DeviceError, pygame.error) as error:
            raise ViewerError(f"cannot open the viewer window ({error}); run with --headless") from None
        pygame.display.set_caption(f"dpl record: {scene.name}")
        self._camera_surfaces: dict[str, pygame.Surface] = {}
        self._renderer: mujoco.Renderer | None = None
        self._overview_surface: pygame.Surface | None = None
        self._overview_at = -np.inf
        self._overview_cost_s = 0.0  # the last overview render [s]
        self._tick_s = np.inf  # smoothed interval between show() calls [s]
        self._last_show = -np.inf

    # --- drawing ------------------------------------------------------------------

    def render_overview(self) -> np.ndarray:
        """The overview camera now, RGB uint8 (H, W, 3) at OVERVIEW_HW (always renders)."""
        if self.overview is None:
            raise ViewerError(f"{self.scene.name}: this viewer has no overview camera")
        if self._renderer is None:
            model = self.scene.model
            model.vis.global_.offheight = max(model.vis.global_.offheight, OVERVIEW_HW[0])
            model.vis.global_.offwidth = max(model.vis.global_.offwidth, OVERVIEW_HW[1])
            self._renderer = mujoco.Renderer(model, *OVERVIEW_HW)
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._renderer.update_scene(self.scene.data, camera=self.overview)
        return self._renderer.render()

    def _overview_panel(self) -> pygame.Surface | None:
        """The overview, re-rendered only as often as the module docstring says."""
        if self.overview is None:
            return None
        now = time.monotonic()
        slow = self._overview_cost_s > 0.5 * self._tick_s
        gap = OVERVIEW_SLOW_GAP_S if slow else 1.0 / OVERVIEW_MAX_HZ
        if self._overview_surface is None or now - self._overview_at >= gap:
            self._overview_surface = _surface(self.render_overview(), 1)
            self._overview_at = now
            self._overview_cost_s = time.monotonic() - now
        return self._overview_surface

    def _draw_hud(self, hud: Hud, top: int) -> None:
        x = MARGIN_PX
        state = hud.state.upper()
        colour = STATE_COLOURS.get(hud.state, TEXT)
        pygame.draw.circle(self.window, colour, (x + 8, top + 11), 7)
        self.window.blit(self._font.render(state, True, colour), (x + 22, top + 2))
        lines = [f"episode {hud.episode} of {hud.episodes}    t = {hud.time_s:5.1f} s",
                 f"device {hud.device}    missed deadlines {hud.missed_deadlines}    successes {hud.successes}"]
        for k, line in enumerate(lines):
            self.window.blit(self._font.render(line, True, TEXT), (x, top + 28 + 24 * k))
        self.window.blit(self._small.render(KEY_HELP, True, DIM), (x, top + 84))

    def show(self, obs: Mapping[str, np.ndarray], hud: Hud) -> list[Event]:
        """Draw this frame (a camera missing from `obs` keeps its last image); returns the session keys."""
        now = time.monotonic()
        interval = now - self._last_show
        self._tick_s = interval if not np.isfinite(self._tick_s) else 0.8 * self._tick_s + 0.2 * interval
        self._last_show = now
        self.window.fill(BACKGROUND)
        x = MARGIN_PX
        for camera, (width, height) in zip(self.cameras, self._panel_sizes, strict=True):
            image = obs.get(f"obs/images/{camera}")
            if image is not None:
                self._camera_surfaces[camera] = _surface(image, self.scale)
            surface = self._camera_surfaces.get(camera)
            if surface is not None:
                self.window.blit(surface, (x, MARGIN_PX))
            else:
                pygame.draw.rect(self.window, (0, 0, 0), (x, MARGIN_PX, width, height))
            label = self._small.render(f"{camera} x{self.scale}", True, TEXT, (0, 0, 0))
            self.window.blit(label, (x + 2, MARGIN_PX + 2))
            x += width + MARGIN_PX
        cameras_h = max((h for _, h in self._panel_sizes), default=0)
        self._draw_hud(hud, MARGIN_PX + cameras_h + MARGIN_PX)
        overview = self._overview_panel()
        if overview is not None:
            left = self.size[0] - MARGIN_PX - OVERVIEW_HW[1]
            self.window.blit(overview, (left, MARGIN_PX))
            self.window.blit(self._small.render(self.overview, True, TEXT, (0, 0, 0)), (left + 2, MARGIN_PX + 2))
        pygame.display.flip()
        return shared_pump().take_session_events()

    def save(self, path: str | Path) -> Path:
        """Write what the window shows now as a PNG."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        pygame.image.save(self.window, str(path))
        return path

    def close(self) -> None:
        """Free the overview's GL context and close the window; safe to call twice."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if pygame.display.get_init():
            pygame.display.quit()


def main(argv: list[str]) -> int:
    """Write a screenshot of the viewer over a stack expert episode, mid-way (the README's picture)."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("MUJOCO_GL", "egl")
    from teleop.scenes import make_scene
    from teleop.scenes.rollout import expert_rollout

    out = Path(argv[0]) if argv else Path("docs/viewer.png")
    steps = int(argv[1]) if len(argv) > 1 else 140
    scene = make_scene("stack")
    obs = {}
    for frame in expert_rollout(scene, "C", 0, images=True, steps=steps):
        obs = frame
    viewer = Viewer(scene, list(scene.cameras), scale=4)
    hud = Hud(episode=2, episodes=5, time_s=steps / scene.default_rate_hz, state="recording", device="keyboard",
              missed_deadlines=0, successes=1)
    viewer.show(obs, hud)
    print(viewer.save(out))
    viewer.close()
    scene.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
