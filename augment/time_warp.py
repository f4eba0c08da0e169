"""Random smooth monotone time warps: the episode replayed at a speed that varies smoothly.

A warp is a local speed v(u) over the source episode (u in source frames):
knot speeds drawn uniformly from [min_speed, max_speed] at evenly spaced
knots, joined by smoothstep curves (3w^2 - 2w^3), so v is continuously
differentiable and never leaves the range of its knots. Output frame k shows
source position u(k), the solution of du/dk = v(u), u(0) = 0: strictly
increasing, and between two output frames it advances by a mean of v, so
every frame-to-frame speed u(k+1) - u(k) lies in [min_speed, max_speed].
The episode ends at the last whole output frame before u reaches T - 1.

The knots (positions and speeds) define the warp completely; they are what an
augmented episode records, with the seed that drew them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

DEFAULT_KNOTS = 5  # knot speeds per episode, ends included
_GRID_PER_FRAME = 8  # samples of v per source frame when inverting k(u)


@dataclass(frozen=True, eq=False)
class TimeWarp:
    """knot_frames: (K,) increasing source positions from 0 to T - 1; knot_speeds: (K,) > 0."""

    knot_frames: np.ndarray
    knot_speeds: np.ndarray

    def speed_at(self, u: np.ndarray) -> np.ndarray:
        """The local speed v(u) (source frames per output frame) at source positions u."""
        knots, speeds = self.knot_frames, self.knot_speeds
        j = np.clip(np.searchsorted(knots, u, side="right") - 1, 0, len(knots) - 2)
        w = np.clip((u - knots[j]) / (knots[j + 1] - knots[j]), 0.0, 1.0)
        return speeds[j] + (speeds[j + 1] - speeds[j]) * (w * w * (3.0 - 2.0 * w))

    def positions(self) -> np.ndarray:
        """Source positions (L,) float64 of the output frames: u(0) = 0, strictly increasing, <= T - 1."""
        last = float(self.knot_frames[-1])
        grid = np.linspace(0.0, last, int(np.ceil(last)) * _GRID_PER_FRAME + 1)
        # k(u) = integral of du / v(u), by trapezoids; inverting it linearly keeps every step a mean of v.
        inverse_speed = 1.0 / self.speed_at(grid)
        k_of_u = np.concatenate([[0.0], np.cumsum(np.diff(grid) * (inverse_speed[1:] + inverse_speed[:-1]) / 2)])
        frames = int(np.floor(k_of_u[-1] + 1e-9)) + 1
        return np.interp(np.arange(frames, dtype=np.float64), k_of_u, grid)

    def to_dict(self) -> dict[str, Any]:
        return {"knot_frames": self.knot_frames.tolist(), "knot_speeds": self.knot_speeds.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TimeWarp:
        return cls(np.asarray(d["knot_frames"], np.float64), np.asarray(d["knot_speeds"], np.float64))


def random_warp(length: int, rng: np.random.Generator, min_speed: float, max_speed: float,
                knots: int = DEFAULT_KNOTS) -> TimeWarp:
    """A warp of an episode of `length` (>= 2) frames with knot speeds uniform in [min_speed, max_speed]."""
    knot_frames = np.linspace(0.0, float(length - 1), knots)
    return TimeWarp(knot_frames, rng.uniform(min_speed, max_speed, knots))
