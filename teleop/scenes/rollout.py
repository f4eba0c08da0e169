"""The standard episode loop, in one place: reset, then command, advance one period, observe.

Recorders, tests, benchmarks and pictures all run scenes this way; the command
rate is the expert's (10 Hz for towel and stack, 50 Hz for the handover).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from teleop.scenes.scene import Scene


def expert_rollout(scene: Scene, position: str | float, seed: int = 0, *, images: bool = False,
                   steps: int | None = None, on_step: Callable[[int], None] | None = None,
                   **reset_params: Any) -> Iterator[dict[str, np.ndarray]]:
    """Yield the first observation, then one after each of the expert's command steps.

    steps: how many command steps (default: the expert's whole demonstration).
    on_step: called with the step index before each command (to perturb mid-episode).
    reset_params: scene-specific reset keywords (the handover's `speed`).
    """
    obs = scene.reset(position, seed, **reset_params)
    expert = scene.expert()
    yield obs
    for step in range(expert.steps if steps is None else steps):
        if on_step is not None:
            on_step(step)
        scene.command(expert.act(obs))
        scene.advance(1.0 / expert.rate_hz)
        obs = scene.observe(images=images)
        yield obs
