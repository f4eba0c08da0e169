"""Where a recording goes: the dataset it appends to, checked before anything is written.

`preflight` refuses, in one line each, what would make a recording write the
wrong thing: unknown positions, a dataset of another task or rate, a leftover
`.partial` (pointing at `dpl repair`), a directory that is not a dataset.
`check_streams` refuses a first frame whose streams the dataset's episodes do
not have, before its episode file exists.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dpl_data.dataset import Dataset
from dpl_data.errors import DplError
from dpl_data.schema import spec_for, stream_difference

if TYPE_CHECKING:
    from teleop.recorder import RecordConfig
    from teleop.scenes.scene import Scene


class RecorderError(DplError):
    """A recording cannot start: bad options, or a dataset it must not write into."""


def preflight(config: RecordConfig, scene: Scene) -> Dataset | None:
    """Check everything a recording needs before anything is written: the positions, and the dataset
    to append to (same task and rate, no leftover .partial). Returns that dataset, or None for a new one."""
    for position in tuple(config.positions) or scene.training_positions:
        scene.resolve_position(position)
    root = Path(config.dataset_dir)
    rate_hz = float(config.rate_hz or scene.default_rate_hz)
    if not (root / "dataset.json").is_file():
        if root.exists() and (not root.is_dir() or any(root.iterdir())):
            raise RecorderError(f"{root}: exists and is not a dataset (no dataset.json); "
                                f"choose another --out, or `dpl repair {root}` if it was one")
        return None
    dataset = Dataset(root)
    if dataset.task != config.task:
        raise RecorderError(f"{root}: holds task {dataset.task!r}, not {config.task!r}; choose another --out")
    if abs(dataset.rate_hz - rate_hz) > 1e-9:
        raise RecorderError(f"{root}: recorded at {dataset.rate_hz:g} Hz, not {rate_hz:g} Hz; "
                            f"use --hz {dataset.rate_hz:g} or another --out")
    partials = dataset.partials()
    if partials:
        raise RecorderError(f"{root}: a killed recording left {partials[0].name}; "
                            f"run `dpl repair {root}` first (it salvages or drops it)")
    return dataset


def open_dataset(config: RecordConfig, scene: Scene) -> Dataset:
    """The dataset to append to, or a new one (after `preflight`)."""
    dataset = preflight(config, scene)
    if dataset is not None:
        return dataset
    try:
        return Dataset.create(config.dataset_dir, config.task, float(config.rate_hz or scene.default_rate_hz))
    except OSError as exc:
        raise RecorderError(f"{config.dataset_dir}: cannot create the dataset ({exc.strerror or exc})") from exc


def stream_specs(scene: Scene, streams: Mapping[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Manifest-style specs (shape, dtype, names, unit) of a frame's streams: what the live stream advertises."""
    names = scene.stream_names()
    specs = {}
    for name, value in sorted(streams.items()):
        spec = spec_for(name)
        shape = list(np.shape(value))
        specs[name] = {"shape": shape, "dtype": str(spec.dtype), "unit": spec.unit,
                       "names": names.get(name, spec.default_names(shape[-1] if shape else 1))}
    return specs


def check_streams(dataset: Dataset, streams: Mapping[str, np.ndarray]) -> None:
    """Refuse, before anything is written, a frame whose streams the dataset's episodes do not have."""
    expected = dataset.manifest.get("streams") or {}
    if not expected:
        return
    found = {"time", *streams}
    difference = stream_difference(expected, found)
    if difference:
        raise RecorderError(f"{dataset.root}: its episodes have other streams ({difference}); "
                            f"record with the same options or into another --out")
    for name, value in streams.items():
        if list(np.shape(value)) != list(expected[name]["shape"]):
            raise RecorderError(f"{dataset.root}: {name} is {list(expected[name]['shape'])} there, "
                                f"{list(np.shape(value))} here; record with the same scene options")
