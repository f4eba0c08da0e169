"""One augmented episode's recipe: speed or time warp, filter, image blending; and its record.

A `Variant` turns a source episode's streams into the derived episode's
streams, and says what was done in the episode's `derivation` attribute (JSON,
see dpl_data/schema.py), from which `Variant.from_derivation` makes the same
variant again:

    {"kind": "speed" | "time_warp",
     "parent": {"dataset": "towel", "file": "episodes/episode_000003.h5", "split": "train", "created": "..."},
     "speed": 0.5,                        # speed: the factor; time_warp: the mean speed
     "length": 400, "parent_length": 200,
     "warp": {"seed": [0, 3, 1], "knot_frames": [...], "knot_speeds": [...],
              "min_speed": 0.5, "max_speed": 1.5} | null,
     "filter": {"sigma": 0.2, "unit": "s", "sigma_frames": 10.0, "streams": "continuous"} | null,
     "image_blend": false,
     "interpolation": {"continuous": "linear", "step": "nearest", "quaternion": "slerp",
                       "image": "nearest" | "linear blend"}}
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from augment.filters import filter_episode
from augment.resample import resample_episode, speed_positions
from augment.time_warp import TimeWarp


@dataclass(frozen=True, eq=False)
class Variant:
    """speed: the factor (kind "speed"); warp and warp_seed: the time warp (kind "time_warp");
    filter_sigma_s: Gaussian sigma [s] or None; image_blend: blend neighbouring frames instead of nearest."""

    kind: str
    speed: float = 1.0
    warp: TimeWarp | None = None
    warp_seed: tuple[int, ...] = ()
    warp_range: tuple[float, float] = (1.0, 1.0)
    filter_sigma_s: float | None = None
    image_blend: bool = False

    def positions(self, length: int) -> np.ndarray:
        """Source positions (L,) of the derived frames for a source of `length` frames."""
        if self.kind == "time_warp":
            assert self.warp is not None
            return self.warp.positions()
        return speed_positions(length, self.speed)

    def is_identity(self) -> bool:
        return self.kind == "speed" and self.speed == 1.0 and not self.filter_sigma_s

    def derive(self, streams: Mapping[str, np.ndarray], rate_hz: float) -> tuple[dict[str, np.ndarray], float]:
        """(derived streams, their mean speed) from the source streams (name -> (T, ...))."""
        positions = self.positions(len(streams["time"]))
        out = resample_episode(streams, positions, rate_hz, self.image_blend)
        if self.filter_sigma_s:
            out = filter_episode(out, self.filter_sigma_s, rate_hz)
        mean_speed = self.speed if self.kind == "speed" else float(positions[-1] / max(len(positions) - 1, 1))
        return out, mean_speed

    def source_label(self) -> str:
        """The episode's short `source`: "augment:speed=0.5", "augment:time-warp", with ",filter=0.2s"."""
        label = f"augment:speed={self.speed:g}" if self.kind == "speed" else "augment:time-warp"
        return label + (f",filter={self.filter_sigma_s:g}s" if self.filter_sigma_s else "")

    def derivation(self, parent: Mapping[str, Any], mean_speed: float, length: int, parent_length: int,
                   rate_hz: float) -> str:
        """The JSON of the `derivation` attribute (module docstring)."""
        record: dict[str, Any] = {
            "kind": self.kind, "parent": dict(parent), "speed": mean_speed,
            "length": length, "parent_length": parent_length, "warp": None, "filter": None,
            "image_blend": self.image_blend,
            "interpolation": {"continuous": "linear", "step": "nearest", "quaternion": "slerp",
                              "image": "linear blend" if self.image_blend else "nearest"},
        }
        if self.warp is not None:
            record["warp"] = {"seed": list(self.warp_seed), **self.warp.to_dict(),
                              "min_speed": self.warp_range[0], "max_speed": self.warp_range[1]}
        if self.filter_sigma_s:
            record["filter"] = {"sigma": self.filter_sigma_s, "unit": "s",
                                "sigma_frames": self.filter_sigma_s * rate_hz, "streams": "continuous"}
        return json.dumps(record, sort_keys=True)

    @classmethod
    def from_derivation(cls, derivation: str | Mapping[str, Any]) -> Variant:
        """The variant an episode's `derivation` describes: apply it to the parent to regenerate the episode."""
        record = json.loads(derivation) if isinstance(derivation, str) else dict(derivation)
        warp = record.get("warp")
        filt = record.get("filter")
        return cls(
            kind=record["kind"],
            speed=float(record["speed"]) if record["kind"] == "speed" else 1.0,
            warp=TimeWarp.from_dict(warp) if warp else None,
            warp_seed=tuple(warp["seed"]) if warp else (),
            warp_range=(warp["min_speed"], warp["max_speed"]) if warp else (1.0, 1.0),
            filter_sigma_s=float(filt["sigma"]) if filt else None,
            image_blend=bool(record.get("image_blend", False)),
        )
