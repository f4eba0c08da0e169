"""The episode loop, in one place: observe, command, advance one period; what the recorder, tests,
pictures and benches all run.

Frame convention (DESIGN.md, episode file): frame k holds the observation at
t = k / rate and the command sent right after it, as the three `action/*`
streams (the scene derives the ones the command lacked: FK of a joint
command, IK of an end-effector command), so every frame of every episode of
a task has the same streams whichever controller made it. The first frame
comes from `reset` with the same `images` choice as every later one.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from dpl_data.errors import SceneError
from teleop.scenes.scene import Command, Scene

# (observation, t [s]) -> the command to send now, or None to hold the last one
Controller = Callable[[Mapping[str, np.ndarray], float], "Command | None"]


@dataclass(frozen=True)
class Frame:
    """One frame: index k, time t = k / rate [s], the observation at t and the command sent right after."""

    index: int
    time: float
    obs: dict[str, np.ndarray]
    command: Command | None
    action: dict[str, np.ndarray]

    @property
    def streams(self) -> dict[str, np.ndarray]:
        """Observation and action streams, keyed by episode stream names (what EpisodeWriter.append takes)."""
        return {**self.obs, **self.action}


def episode_frames(scene: Scene, controller: Controller, first_obs: Mapping[str, np.ndarray], *, rate_hz: float,
                   frames: int, images: bool, on_step: Callable[[int], None] | None = None) -> Iterator[Frame]:
    """Run `frames` command periods from a scene just reset (its first observation `first_obs`).

    Each frame: `on_step(k)` (to perturb mid-episode), the controller's command
    for the observation, the frame is yielded, then the scene advances one
    period and is observed (with images only if `images`). After the last
    frame has been consumed the scene has advanced `frames` periods, where
    `success()` is judged.
    """
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise SceneError(f"{scene.name}: command rate must be > 0 Hz, got {rate_hz}")
    period = 1.0 / rate_hz
    obs = dict(first_obs)
    for k in range(frames):
        t = k * period
        if on_step is not None:
            on_step(k)
        command = controller(obs, t)
        if command is not None:
            scene.command(command)
        yield Frame(k, t, obs, command, scene.action())
        scene.advance(period)
        obs = scene.observe(images=images)


def expert_episode(scene: Scene, position: str | float, seed: int = 0, *, rate_hz: float | None = None,
                   images: bool = False, frames: int | None = None, on_step: Callable[[int], None] | None = None,
                   **reset_params: Any) -> Iterator[Frame]:
    """Reset and run the scene's expert: the whole demonstration at `rate_hz` (default the expert's own).

    frames: how many frames (default: the demonstration's length at that rate).
    reset_params: scene-specific reset keywords (the handover's `speed`).
    """
    obs = scene.reset(position, seed, images=images, **reset_params)
    expert = scene.expert()
    rate = expert.rate_hz if rate_hz is None else float(rate_hz)
    count = expert.frames(rate) if frames is None else int(frames)
    yield from episode_frames(scene, expert.act, obs, rate_hz=rate, frames=count, images=images, on_step=on_step)


def expert_rollout(scene: Scene, position: str | float, seed: int = 0, *, images: bool = False,
                   steps: int | None = None, on_step: Callable[[int], None] | None = None,
                   **reset_params: Any) -> Iterator[dict[str, np.ndarray]]:
    """Observations only, the first and one after each command step (steps + 1 in all): `expert_episode`
    for callers that need no commands (the viewer's screenshot)."""
    for frame in expert_episode(scene, position, seed, images=images, frames=steps, on_step=on_step,
                                **reset_params):
        yield frame.obs
    yield scene.observe(images=images)
