"""Per-dimension min-max normalization, fitted on the training split and kept in the manifest.

Paper 002 (Sec. II-D) scales the human arm positions and the robot joints to
[0, 1] before training. The range is measured over the training split only, so
validation and test data are scaled the way the model will see new data. A
joint that barely moves would be scaled by 1 / (high - low), which turns sensor
noise into full-range jumps; so the range has a floor, `min_range` (in the
stream's own unit: rad, m), widened symmetrically around the measured middle:
a constant joint maps to the middle of the output range.

Stored in `dataset.json` under "normalization" as
    {"split": "train", "episodes": N, "streams": {name: MinMax.to_dict()}}
where each entry holds the measured `low`/`high` and the affine map both ways
(`y = x * scale + offset`, `x = (y - offset) / scale`), so a reader in another
language needs no code of ours.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dpl_data.dataset import Dataset
from dpl_data.errors import DatasetError
from dpl_data.schema import is_image

MANIFEST_KEY = "normalization"
DEFAULT_MIN_RANGE = 1e-2  # in the stream's unit: 0.01 rad (0.6 deg) or 1 cm


@dataclass(frozen=True, eq=False)
class MinMax:
    """Per-dimension affine map of [low, high] onto `out_range`, the range floored at `min_range`.

    low, high: (D,) minimum and maximum over the training split, in the stream's unit.
    """

    low: np.ndarray
    high: np.ndarray
    out_range: tuple[float, float] = (0.0, 1.0)
    min_range: float = DEFAULT_MIN_RANGE
    scale: np.ndarray = field(init=False, repr=False, compare=False)
    offset: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        low = np.asarray(self.low, np.float64).reshape(-1)
        high = np.asarray(self.high, np.float64).reshape(-1)
        out_low, out_high = (float(v) for v in self.out_range)
        if low.shape != high.shape or low.size == 0:
            raise DatasetError(f"normalization: low {low.shape} and high {high.shape} must be equal, non-empty (D,)")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high >= low)):
            raise DatasetError("normalization: low and high must be finite with high >= low")
        if not (np.isfinite(out_low) and np.isfinite(out_high) and out_high > out_low):
            raise DatasetError(f"normalization: output range {self.out_range} must be finite and increasing")
        if not (np.isfinite(self.min_range) and self.min_range > 0):
            raise DatasetError(f"normalization: min_range must be > 0, got {self.min_range}")
        middle = (low + high) / 2
        span = np.maximum(high - low, self.min_range)
        scale = (out_high - out_low) / span
        offset = out_low - (middle - span / 2) * scale
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        object.__setattr__(self, "out_range", (out_low, out_high))
        object.__setattr__(self, "min_range", float(self.min_range))
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "offset", offset)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MinMax):
            return NotImplemented
        return (np.array_equal(self.low, other.low) and np.array_equal(self.high, other.high)
                and self.out_range == other.out_range and self.min_range == other.min_range)

    __hash__ = None  # type: ignore[assignment]  # holds arrays

    @property
    def width(self) -> int:
        return int(self.low.size)

    def _check(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x)
        if x.ndim == 0 or x.shape[-1] != self.width:
            raise DatasetError(f"normalization: data of shape {x.shape}, expected (..., {self.width})")
        return x

    def apply(self, x: np.ndarray) -> np.ndarray:
        """(..., D) in the stream's unit -> (..., D) float32 in `out_range` (for training-split data)."""
        x = self._check(x)
        return (x.astype(np.float64) * self.scale + self.offset).astype(np.float32)

    def invert(self, y: np.ndarray) -> np.ndarray:
        """(..., D) normalized -> (..., D) float32 in the stream's unit: what a model's output is turned back by."""
        y = self._check(y)
        return ((y.astype(np.float64) - self.offset) / self.scale).astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        return {
            "low": self.low.tolist(), "high": self.high.tolist(), "out_range": list(self.out_range),
            "min_range": self.min_range, "scale": self.scale.tolist(), "offset": self.offset.tolist(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> MinMax:
        """The inverse of `to_dict` (scale and offset are recomputed, not trusted)."""
        try:
            return cls(np.asarray(d["low"], np.float64), np.asarray(d["high"], np.float64),
                       tuple(d.get("out_range", (0.0, 1.0))), float(d.get("min_range", DEFAULT_MIN_RANGE)))
        except (KeyError, TypeError, ValueError) as exc:
            raise DatasetError(f"normalization entry unreadable ({exc.__class__.__name__}: {exc})") from exc


def _check_streams(dataset: Dataset, streams: Sequence[str]) -> None:
    known = dataset.manifest.get("streams", {})
    if not streams:
        raise DatasetError(f"{dataset.root}: no streams given to normalize")
    for name in streams:
        if name not in known:
            choices = ", ".join(n for n in sorted(known) if not is_image(n) and n != "time")
            raise DatasetError(f"{dataset.root}: no stream {name!r}; numeric streams: {choices}")
        if is_image(name) or name == "time":
            raise DatasetError(f"{dataset.root}: {name} cannot be min-max normalized (images and time are not)")


def fit_minmax(dataset: Dataset, streams: Sequence[str], split: str = "train",
               out_range: tuple[float, float] = (0.0, 1.0), min_range: float = DEFAULT_MIN_RANGE,
               ) -> dict[str, MinMax]:
    """Per-dimension min and max of each stream over the episodes of `split` (all episodes if None)."""
    _check_streams(dataset, streams)
    low: dict[str, np.ndarray] = {}
    high: dict[str, np.ndarray] = {}
    count = 0
    for episode in dataset.iter_episodes(split):
        count += 1
        for name in streams:
            values = episode[name].reshape(episode.length, -1)
            low[name] = np.minimum(low[name], values.min(axis=0)) if name in low else values.min(axis=0)
            high[name] = np.maximum(high[name], values.max(axis=0)) if name in high else values.max(axis=0)
    if count == 0:
        raise DatasetError(f"{dataset.root}: no episodes in split {split!r} to fit the normalization on")
    return {name: MinMax(low[name], high[name], out_range, min_range) for name in streams}


def store_normalization(dataset: Dataset, ranges: Mapping[str, MinMax], split: str = "train") -> None:
    """Write `ranges` into the manifest's "normalization", keeping entries of other streams."""
    current = dataset.manifest.get(MANIFEST_KEY) or {}
    entries = dict(current.get("streams", {})) if isinstance(current, Mapping) else {}
    entries.update({name: minmax.to_dict() for name, minmax in ranges.items()})
    episodes = sum(1 for e in dataset.episodes if split is None or e.get("split") == split)
    dataset.update(**{MANIFEST_KEY: {"split": split, "episodes": episodes, "streams": entries}})


def load_normalization(dataset: Dataset) -> dict[str, MinMax]:
    """The manifest's stored ranges by stream ({} if none were stored)."""
    stored = dataset.manifest.get(MANIFEST_KEY)
    if not stored:
        return {}
    if not isinstance(stored, Mapping) or not isinstance(stored.get("streams"), Mapping):
        raise DatasetError(f"{dataset.root}: manifest 'normalization' must hold a 'streams' mapping")
    return {name: MinMax.from_dict(entry) for name, entry in stored["streams"].items()}


def ranges_to_json(ranges: Mapping[str, MinMax]) -> dict[str, dict[str, Any]]:
    """{stream: MinMax.to_dict()}: how a windows file or a run directory records its normalization."""
    return {name: minmax.to_dict() for name, minmax in ranges.items()}


def ranges_from_json(entries: Mapping[str, Mapping[str, Any]]) -> dict[str, MinMax]:
    return {name: MinMax.from_dict(entry) for name, entry in entries.items()}
