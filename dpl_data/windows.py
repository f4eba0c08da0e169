"""Sliding windows over episodes (paper 002, Sec. II-D, eq. (2)) and the file `dpl segment` writes.

Paper 002 cuts each demonstration into overlapping sub-sequences to have more
training pairs: with input features F_x (the human palm and elbow) and output
features F_y (the robot joints),

    x_t = F_x[t, ..., t + NX - 1]        (NX frames)
    y_t = F_y[t + offset, ..., t + offset + NY - 1]        (NY frames; offset = 0 in the paper)

for every start t whose two windows both lie inside the episode. With the
paper's NX = NY = 10 and offset 0 the input and target windows cover the same
frames (the robot motion that goes with the observed human motion), and an
episode of T frames gives T - NX + 1 windows at stride 1, as the paper says
(its "t = 0, ..., T - NX + 1" counts one start too many: the last window
would run past the episode). In general the starts are
t = 0, stride, 2 * stride, ... up to T - max(NX, offset + NY).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from dpl_data.dataset import Dataset
from dpl_data.episode_writer import HDF5_LIBVER_NO_SWMR
from dpl_data.errors import DatasetError, DplError
from dpl_data.normalization import MinMax, ranges_from_json, ranges_to_json
from dpl_data.schema import is_image

WINDOWS_FORMAT = 1


class WindowError(DplError):
    """A window does not fit the episodes, or a windows file is not one."""


@dataclass(frozen=True, eq=False)
class Windows:
    """Stacked windows from many episodes.

    inputs: (N, NX, D_in) float32; targets: (N, NY, D_out) float32;
    episode: (N,) int64, the index of the window's episode (in the manifest when
    made by `segment_dataset`); start: (N,) int64, the first frame of its input window.
    """

    inputs: np.ndarray
    targets: np.ndarray
    episode: np.ndarray
    start: np.ndarray

    def __len__(self) -> int:
        return int(self.inputs.shape[0])


def window_starts(length: int, nx: int, ny: int, stride: int = 1, offset: int = 0) -> np.ndarray:
    """First frames t of the windows of an episode of `length` frames: 0, stride, ... <= length - max(nx, offset+ny)."""
    if nx < 1 or ny < 1 or stride < 1 or offset < 0:
        raise WindowError(f"windows need nx, ny, stride >= 1 and offset >= 0 (got {nx}, {ny}, {stride}, {offset})")
    span = max(nx, offset + ny)
    if length < span:
        return np.empty(0, np.int64)
    return np.arange(0, length - span + 1, stride, dtype=np.int64)


def make_windows(arrays_in: Sequence[np.ndarray], arrays_out: Sequence[np.ndarray], nx: int, ny: int,
                 stride: int = 1, offset: int = 0, episode_ids: Sequence[int] | None = None) -> Windows:
    """Windows of per-episode arrays: arrays_in[k] (T_k, D_in) and arrays_out[k] (T_k, D_out).

    episode_ids: what to record as each episode's index (default 0, 1, 2, ...).
    An episode shorter than the windows is refused: it would silently give none.
    """
    if len(arrays_in) != len(arrays_out):
        raise WindowError(f"{len(arrays_in)} input episodes but {len(arrays_out)} target episodes")
    ids = list(range(len(arrays_in))) if episode_ids is None else [int(i) for i in episode_ids]
    inputs, targets, episodes, starts = [], [], [], []
    span = max(nx, offset + ny)
    for k, (x, y) in enumerate(zip(arrays_in, arrays_out, strict=True)):
        x, y = np.asarray(x), np.asarray(y)
        if x.ndim != 2 or y.ndim != 2 or len(x) != len(y):
            raise WindowError(f"episode {ids[k]}: inputs {x.shape} and targets {y.shape} must be (T, D) of equal T")
        t = window_starts(len(x), nx, ny, stride, offset)
        if len(x) < span:
            raise WindowError(f"episode {ids[k]}: {len(x)} frames, shorter than the window ({span} frames)")
        # sliding_window_view is a view: (T - n + 1, D, n); the fancy index copies only the windows kept.
        inputs.append(np.lib.stride_tricks.sliding_window_view(x, nx, axis=0)[t].transpose(0, 2, 1))
        targets.append(np.lib.stride_tricks.sliding_window_view(y[offset:], ny, axis=0)[t].transpose(0, 2, 1))
        episodes.append(np.full(len(t), ids[k], np.int64))
        starts.append(t)
    if not inputs:
        raise WindowError("no episodes to cut windows from")
    return Windows(np.concatenate(inputs).astype(np.float32), np.concatenate(targets).astype(np.float32),
                   np.concatenate(episodes), np.concatenate(starts))


def check_streams(dataset: Dataset, names: Sequence[str], role: str) -> None:
    """Refuse names that are not numeric streams of the dataset, listing the ones it has."""
    known = dataset.manifest.get("streams", {})
    if not names:
        raise DatasetError(f"{dataset.root}: no {role} streams given")
    for name in names:
        if name not in known or is_image(name) or name == "time":
            choices = ", ".join(n for n in sorted(known) if not is_image(n) and n != "time")
            raise DatasetError(f"{dataset.root}: no numeric stream {name!r} for {role}; streams: {choices}")


def _features(episode: Any, names: Sequence[str], normalization: Mapping[str, MinMax] | None) -> np.ndarray:
    """(T, sum of widths) float32: the named streams side by side, each normalized if a range is given."""
    columns = []
    for name in names:
        values = episode[name].reshape(episode.length, -1)
        if normalization is not None and name in normalization:
            values = normalization[name].apply(values)
        columns.append(values.astype(np.float32, copy=False))
    return np.concatenate(columns, axis=1)


def segment_dataset(dataset: Dataset, inputs: Sequence[str], targets: Sequence[str], nx: int, ny: int,
                    stride: int = 1, split: str | None = None, normalization: Mapping[str, MinMax] | None = None,
                    offset: int = 0) -> Windows:
    """Windows over every episode of `split` (None: all), input and target streams concatenated in the given order.

    `episode` in the result indexes the manifest's episode list. Streams with a
    range in `normalization` are normalized before cutting; the others stay raw.
    """
    check_streams(dataset, inputs, "input")
    check_streams(dataset, targets, "target")
    span = max(nx, offset + ny)
    arrays_in, arrays_out, ids = [], [], []
    for index, entry in enumerate(dataset.episodes):
        if split is not None and entry.get("split") != split:
            continue
        if int(entry.get("length", span)) < span:
            raise WindowError(f"{dataset.episode_path(entry)}: {entry['length']} frames, shorter than the window "
                              f"({span} frames)")
        with dataset.open_episode(entry) as episode:
            arrays_in.append(_features(episode, inputs, normalization))
            arrays_out.append(_features(episode, targets, normalization))
        ids.append(index)
    if not ids:
        where = f"in split {split!r}" if split is not None else "at all"
        raise DatasetError(f"{dataset.root}: no episodes {where} to cut windows from")
    return make_windows(arrays_in, arrays_out, nx, ny, stride, offset, episode_ids=ids)


def write_windows(windows: Windows, path: str | os.PathLike[str], *, meta: Mapping[str, Any] | None = None,
                  normalization: Mapping[str, MinMax] | None = None) -> Path:
    """Write the `dpl segment` file: datasets inputs, targets, episode, start; JSON attributes.

    meta: what to record beside the arrays (streams, nx, ny, stride, episode
    files, ...), stored as the JSON attribute "meta". Written to a temporary
    file and renamed, and never over an existing file.
    """
    path = Path(path)
    if path.exists():
        raise WindowError(f"{path}: exists already; choose another --out")
    if not path.parent.is_dir():
        raise WindowError(f"{path.parent}: no such directory")
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with h5py.File(tmp, "w", libver=HDF5_LIBVER_NO_SWMR) as f:
            f.attrs["dpl_windows"] = WINDOWS_FORMAT
            f.attrs["meta"] = json.dumps(dict(meta or {}))
            f.attrs["normalization"] = json.dumps(ranges_to_json(normalization or {}))
            for name in ("inputs", "targets", "episode", "start"):
                f.create_dataset(name, data=getattr(windows, name))
        os.link(tmp, path)  # fails rather than overwrite
    finally:
        tmp.unlink(missing_ok=True)
    return path


def read_windows(path: str | os.PathLike[str]) -> tuple[Windows, dict[str, Any], dict[str, MinMax]]:
    """(windows, meta, normalization) from a file `write_windows` wrote."""
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("dpl_windows") != WINDOWS_FORMAT:
                raise WindowError(f"{path}: not a dpl windows file")
            windows = Windows(*(f[name][()] for name in ("inputs", "targets", "episode", "start")))
            meta = json.loads(f.attrs["meta"])
            ranges = ranges_from_json(json.loads(f.attrs["normalization"]))
    except (OSError, KeyError, ValueError) as exc:
        raise WindowError(f"{path}: unreadable windows file ({exc.__class__.__name__})") from exc
    return windows, meta, ranges
