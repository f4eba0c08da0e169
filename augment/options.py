"""What `dpl augment` was asked to do, checked at the door.

Everything is validated before a file is opened for writing, so bad input
leaves nothing behind: a speed of 0, a negative one, 'abc', an empty list, a
speed range upside down, a filter sigma <= 0, no work at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dpl_data.errors import DplError


class AugmentError(DplError):
    """Bad augmentation options, or a dataset augment cannot work on."""


def _positive(value: float, what: str) -> float:
    if not (math.isfinite(value) and value > 0):
        raise AugmentError(f"{what} must be a finite number > 0, got {value:g}")
    return float(value)


def parse_speeds(text: str) -> tuple[float, ...]:
    """'0.5,1.5' -> (0.5, 1.5); refuses empty lists, non-numbers, speeds <= 0 and repeats."""
    items = [item.strip() for item in text.split(",")]
    if not any(items):
        raise AugmentError(f"--speeds: empty list {text!r}; give speeds like 0.5,1.5")
    speeds: list[float] = []
    for item in items:
        if not item:
            raise AugmentError(f"--speeds: empty entry in {text!r}")
        try:
            value = float(item)
        except ValueError:
            raise AugmentError(f"--speeds: {item!r} is not a number (in {text!r})") from None
        value = _positive(value, f"--speeds: speed {item!r}")
        if value in speeds:
            raise AugmentError(f"--speeds: {item} given twice")
        speeds.append(value)
    return tuple(speeds)


@dataclass(frozen=True)
class AugmentOptions:
    """speeds: factors (2.0 plays twice as fast); time_warps: random warps per episode, local speed in
    [min_speed, max_speed], drawn from `seed`; filter_sigma_s: Gaussian sigma [s] over continuous streams;
    image_blend: blend neighbouring frames; include_original: copy the originals too; workers: processes."""

    speeds: tuple[float, ...] = ()
    time_warps: int = 0
    min_speed: float = 0.5
    max_speed: float = 1.5
    seed: int = 0
    filter_sigma_s: float | None = None
    image_blend: bool = False
    include_original: bool = True
    workers: int = 1

    def __post_init__(self) -> None:
        for speed in self.speeds:
            _positive(speed, "--speeds: speed")
        if self.time_warps < 0:
            raise AugmentError(f"--time-warp must be >= 0, got {self.time_warps}")
        _positive(self.min_speed, "--min-speed")
        _positive(self.max_speed, "--max-speed")
        if self.min_speed > self.max_speed:
            raise AugmentError(f"--min-speed {self.min_speed:g} is above --max-speed {self.max_speed:g}")
        if self.filter_sigma_s is not None:
            _positive(self.filter_sigma_s, "--filter-sigma")
        if self.workers < 1:
            raise AugmentError(f"--workers must be >= 1, got {self.workers}")
        if not self.speeds and not self.time_warps:
            raise AugmentError("nothing to do: give --speeds (e.g. 0.5,1.5) and/or --time-warp N")
