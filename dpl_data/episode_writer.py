"""Crash-safe episode writing: frames go to a SWMR `.partial` file, `finish()` renames it.

Why this shape: a recorder can be killed at any frame. HDF5's single-writer /
multiple-reader mode keeps the file consistent on disk after every flush, so a
killed writer leaves a `.partial` that `dpl repair` can still read; and since
the finished name only appears through an atomic rename, a file called
`episode_N.h5` is always complete.

Frames are buffered and written in blocks (h5py costs ~0.3 ms per resize+write,
so one frame at a time reaches only a few percent of `np.save`); a block is
written when it holds `block_frames` frames (by default as many as fit in
4 MiB, 16 to 256) or when `flush_interval_s` has passed since the last flush,
whichever comes first. The interval is checked when a frame arrives; a
recorder that pauses calls `flush_if_due()` from its idle loop, and `flush()`
forces one.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import time as _time
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from dpl_data.errors import DplError, DplWarning, EpisodeFileError, SchemaError
from dpl_data.schema import coerce_frame, is_image, normalize_attributes, spec_for, stream_difference
from dpl_data.storage_layout import layout_for

PARTIAL_SUFFIX = ".partial"
# SWMR needs superblock version 3, which HDF5 1.10 introduced; capping the format at 1.10 keeps every
# object readable by the 1.10 tools users have (h5dump, HDFView, MATLAB): with "latest" the HDF5 2.0
# inside h5py encodes the bool attributes in a datatype version that 1.10 and 1.12 cannot read.
HDF5_LIBVER = ("v110", "v110")
# Files written without SWMR (exports, windows) may start from the oldest format, capped the same way.
HDF5_LIBVER_NO_SWMR = ("earliest", HDF5_LIBVER[1])
# Default block size: about 4 MiB of frames (fewer, larger HDF5 writes), 16 to 256 frames.
BLOCK_BYTES = 4 * 2**20
BLOCK_FRAMES_RANGE = (16, 256)


def partial_path(final: Path) -> Path:
    """`episodes/.episode_000042.h5.partial` for `episodes/episode_000042.h5`."""
    return final.with_name("." + final.name + PARTIAL_SUFFIX)


def final_path(partial: Path) -> Path:
    """Inverse of `partial_path`."""
    name = partial.name
    if not (name.startswith(".") and name.endswith(PARTIAL_SUFFIX)):
        raise EpisodeFileError(f"{partial}: not a partial episode name (.NAME.h5.partial)")
    return partial.with_name(name[1 : -len(PARTIAL_SUFFIX)])


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def fsync_path(path: Path) -> None:
    """fsync a file, or a directory (which makes a rename in it durable), by its path."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class EpisodeWriter:
    """Append frames to one episode; `finish()` makes it a finished episode file.

    path: the final file name (`.../episode_000042.h5`); it must not exist yet.
    attrs: root attributes (`task` and `rate_hz` required; see schema.ATTRIBUTE_TYPES).
    names: per-stream dimension labels, e.g. {"obs/joints": ["shoulder", ...]}.
    camera_info: per-camera attributes, e.g. {"left": {"fovy": 45, "pos": [...], "quat": [...]}}.
    on_finish: called with the final path after the rename (the dataset adds it to its manifest).
        If it fails (DplError or OSError: the lock not free within its timeout, a bad manifest),
        finish() still returns the committed path; it warns (DplWarning) and keeps the reason in
        `manifest_error`, and `dpl repair` enters the episode later.
    check_before_commit: called with the closed, fsynced `.partial` before the rename; if it
        raises, finish() raises and the partial stays (discard() drops it): how a dataset refuses
        an episode that does not match it before the episode is committed.

    The streams are fixed by the first frame; every later frame must carry the same ones.
    Leaving a `with` block by an exception keeps the flushed `.partial` for `dpl repair`.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        attrs: Mapping[str, Any],
        *,
        names: Mapping[str, list[str]] | None = None,
        camera_info: Mapping[str, Mapping[str, Any]] | None = None,
        block_frames: int | None = None,
        flush_interval_s: float = 1.0,
        on_finish: Callable[[Path], None] | None = None,
        check_before_commit: Callable[[Path], None] | None = None,
    ) -> None:
        self.path = Path(path)
        self.partial = partial_path(self.path)
        attrs = dict(attrs)
        attrs.setdefault("created", now_iso())
        self.attrs = normalize_attributes(attrs)
        self._names = {k: list(v) for k, v in (names or {}).items()}
        for key in self._names:
            spec_for(key)
        self._camera_info = {k: dict(v) for k, v in (camera_info or {}).items()}
        if (block_frames is not None and block_frames < 1) or flush_interval_s <= 0:
            raise SchemaError("block_frames must be >= 1 and flush_interval_s > 0")
        self.block_frames = int(block_frames) if block_frames is not None else 0  # 0: sized by the first frame
        self.flush_interval_s = float(flush_interval_s)
        self._on_finish = on_finish
        self._check_before_commit = check_before_commit
        self.manifest_error: str | None = None  # why on_finish failed for a finished episode, if it did
        if self.path.exists():
            raise EpisodeFileError(f"{self.path}: already exists; finished episodes are never rewritten")
        if not self.path.parent.is_dir():
            raise EpisodeFileError(f"{self.path.parent}: no such directory")
        try:
            self._file: h5py.File | None = h5py.File(self.partial, "w-", libver=HDF5_LIBVER)
        except (OSError, FileExistsError) as exc:
            raise EpisodeFileError(f"{self.partial}: cannot create ({exc})") from exc
        for key, value in self.attrs.items():
            self._file.attrs[key] = value
        self._streams: tuple[str, ...] | None = None
        self._shapes: dict[str, tuple[int, ...]] = {}
        self._image_blocks: list[tuple[str, np.ndarray]] = []
        self._numeric_columns: list[tuple[str, slice, int]] = []
        self._numeric_block = np.empty((0, 0), np.float32)
        self._time_block = np.empty(0, np.float64)
        self._datasets: dict[str, h5py.Dataset] = {}
        self._buffered = 0
        self._written = 0
        self._last_time = -np.inf
        self._last_flush = _time.monotonic()

    # --- appending ----------------------------------------------------------------

    @property
    def flushed_frames(self) -> int:
        """Frames on disk: what a reader (or `dpl repair` after a kill) can see."""
        return self._written

    @property
    def frames(self) -> int:
        """Frames appended so far (written or buffered)."""
        return self._written + self._buffered

    def append(self, frame: Mapping[str, Any], time: float | None = None) -> None:
        """Add one frame: stream name -> value; `time` [s] here or as frame["time"].

        A refused frame (NaN, wrong shape, missing stream) raises SchemaError and
        changes nothing, so the caller may go on with the next frame.
        """
        if self._file is None:
            raise EpisodeFileError(f"{self.partial}: writer already finished or discarded")
        if time is not None:
            frame = {**frame, "time": time}
        if "time" not in frame:
            raise SchemaError("frame has no time: pass time= or a 'time' entry")
        if self._streams is None:
            self._start_streams(frame)
            self._create_datasets()
        elif len(frame) != len(self._streams) or any(name not in frame for name in self._streams):
            raise SchemaError(f"frame streams differ from the first frame: {stream_difference(self._streams, frame)}")
        t = float(frame["time"])
        if not t > self._last_time:  # also refuses NaN
            raise SchemaError(f"time must increase: {t} after {self._last_time}")
        row = self._buffered
        # Copy into the blocks' preallocated row; the row only counts once every stream passed.
        for name, block in self._image_blocks:
            value = frame[name]
            if not isinstance(value, np.ndarray) or value.dtype != np.uint8 or value.shape != block.shape[1:]:
                coerce_frame(name, value)  # raises with the precise reason
                raise SchemaError(f"{name}: frame shape {np.shape(value)}, first frame had {block.shape[1:]}")
            block[row] = value
        numeric = self._numeric_block[row]
        for name, columns, size in self._numeric_columns:
            value = frame[name]
            if not isinstance(value, np.ndarray):
                value = np.asarray(value)
            if value.size != size or value.dtype.kind not in "fiub":
                coerce_frame(name, value)
                raise SchemaError(f"{name}: frame has {value.size} values, first frame had {size}")
            numeric[columns] = value.reshape(-1)
        if not np.isfinite(numeric).all():  # one check for all float32 streams; then find the culprit
            bad = [name for name, columns, _ in self._numeric_columns if not np.isfinite(numeric[columns]).all()]
            raise SchemaError(f"{', '.join(bad)}: NaN or Inf refused")
        self._time_block[row] = t
        self._buffered = row + 1
        self._last_time = t
        if self._buffered >= self.block_frames or self._flush_due():
            self.flush()

    def _start_streams(self, frame: Mapping[str, Any]) -> None:
        """The first frame fixes the streams, their shapes and the block buffers.

        Images get a block each; every float32 stream is a column range of one
        shared block, so a frame's NaN check is one call.
        """
        coerced = {name: coerce_frame(name, value) for name, value in frame.items()}
        self._streams = tuple(sorted(coerced))
        self._shapes = {name: tuple(v.shape) for name, v in coerced.items()}
        if not self.block_frames:
            frame_bytes = sum(v.nbytes for v in coerced.values())
            self.block_frames = int(np.clip(BLOCK_BYTES // max(frame_bytes, 1), *BLOCK_FRAMES_RANGE))
        self._image_blocks = [(name, np.empty((self.block_frames, *self._shapes[name]), np.uint8))
                              for name in self._streams if is_image(name)]
        self._numeric_columns, width = [], 0
        for name in self._streams:
            if not is_image(name) and name != "time":
                size = int(np.prod(self._shapes[name], dtype=int))
                self._numeric_columns.append((name, slice(width, width + size), size))
                width += size
        self._numeric_block = np.empty((self.block_frames, width), np.float32)
        self._time_block = np.empty(self.block_frames, np.float64)

    def _block_rows(self, name: str, count: int) -> np.ndarray:
        """The first `count` buffered frames of one stream, shaped as its dataset."""
        if name == "time":
            return self._time_block[:count]
        for image, block in self._image_blocks:
            if image == name:
                return block[:count]
        for numeric, columns, _ in self._numeric_columns:
            if numeric == name:
                return self._numeric_block[:count, columns].reshape(count, *self._shapes[name])
        raise KeyError(name)

    def append_block(self, streams: Mapping[str, np.ndarray]) -> None:
        """Add many frames at once: name -> (N, ...) arrays, with 'time' among them.

        Checked as a whole (streams, dtypes, shapes, NaN/Inf, increasing time) and
        written straight to the file: what converters and augmenters use. A
        refused block changes nothing.
        """
        if self._file is None:
            raise EpisodeFileError(f"{self.partial}: writer already finished or discarded")
        if "time" not in streams:
            raise SchemaError("block has no 'time' stream")
        length = len(streams["time"])
        for name, values in streams.items():
            if len(values) != length:
                raise SchemaError(f"{name}: {len(values)} frames, but time has {length}")
        if length == 0:
            return
        if self._streams is None:  # the first frame fixes the streams, as in append()
            self._start_streams({name: values[0] for name, values in streams.items()})
            self._create_datasets()
        difference = stream_difference(self._streams or (), streams)
        if difference:
            raise SchemaError(f"block streams differ from the first frame: {difference}")
        arrays = {name: self._checked_block(name, np.asarray(values), length) for name, values in streams.items()}
        time = arrays["time"]
        if not (time[0] > self._last_time and np.all(np.diff(time) > 0)):
            raise SchemaError(f"time must increase through the block (after {self._last_time})")
        self._write_buffered()  # frames buffered by append() go first
        self._write_rows(arrays.__getitem__, length)
        self._last_time = float(time[-1])
        self._file.flush()
        self._last_flush = _time.monotonic()

    def copy_from(self, sources: Mapping[str, Any], length: int, block_frames: int = 256) -> None:
        """Copy the first `length` frames of sliceable streams (h5py datasets, arrays) in blocks,
        reading one block at a time: how repair and HDF5-to-HDF5 conversion copy an episode."""
        for start in range(0, length, block_frames):
            stop = min(start + block_frames, length)
            self.append_block({name: source[start:stop] for name, source in sources.items()})

    def _checked_block(self, name: str, values: np.ndarray, length: int) -> np.ndarray:
        shape = self._shapes[name]
        spec = spec_for(name)
        if spec.image:
            if values.dtype != np.uint8 or values.shape[1:] != shape:
                raise SchemaError(f"{name}: block of {values.dtype} {values.shape[1:]}, expected uint8 {shape}")
            return values
        if values.dtype.kind not in "fiub" or values[0].size != int(np.prod(shape, dtype=int)):
            raise SchemaError(f"{name}: block frames of {values.dtype} {values.shape[1:]}, expected {shape}")
        values = values.astype(spec.dtype, copy=False).reshape(length, *shape)
        finite = np.isfinite(values.reshape(length, -1)).all(axis=1)
        if not finite.all():
            raise SchemaError(f"{name}: NaN or Inf refused (block frame {int(np.argmin(finite))})")
        return values

    def _flush_due(self) -> bool:
        return _time.monotonic() - self._last_flush >= self.flush_interval_s

    def flush_if_due(self) -> bool:
        """Flush the buffered frames if `flush_interval_s` has passed since the last flush; True if it did.

        append() checks the interval only when a frame arrives; a recorder that
        stops appending (paused, waiting for the operator) calls this from its
        idle loop so that its frames still reach the disk within the interval.
        Cheap when nothing is due (one clock read). Call it from the thread that
        appends: h5py is not safe for one file across threads, hence no timer.
        """
        if self._file is None or not self._buffered or not self._flush_due():
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Write the buffered frames as one block and flush the file (readers see them)."""
        self._write_buffered()
        assert self._file is not None
        self._file.flush()
        self._last_flush = _time.monotonic()

    def _write_buffered(self) -> None:
        assert self._file is not None
        if self._buffered:
            self._write_rows(lambda name: self._block_rows(name, self._buffered), self._buffered)
            self._buffered = 0

    def _write_rows(self, rows: Callable[[str], np.ndarray], count: int) -> None:
        """Extend every dataset by `count` frames, `rows(name)` giving each stream's (count, ...) array."""
        start, stop = self._written, self._written + count
        for name in self._streams or ():  # sorted: "time" is written last (repair relies on it)
            dataset = self._datasets[name]
            dataset.resize(stop, axis=0)
            dataset[start:stop] = rows(name)
        self._written = stop

    def _create_datasets(self) -> None:
        assert self._file is not None and self._streams is not None
        for name in self._streams:
            spec = spec_for(name)
            shape = self._shapes[name]
            chunks, compression = layout_for(spec, shape)
            dataset = self._datasets[name] = self._file.create_dataset(
                name, shape=(0, *shape), maxshape=(None, *shape), dtype=spec.dtype,
                chunks=chunks, compression=compression,
            )
            width = shape[-1] if shape else 1
            dataset.attrs["unit"] = spec.unit
            dataset.attrs["names"] = self._names.get(name, spec.default_names(width))
            if is_image(name):
                info = self._camera_info.get(name.rsplit("/", 1)[-1], {})
                for key, value in info.items():
                    dataset.attrs[key] = value if not isinstance(value, dict) else json.dumps(value)
        # From here on the file is consistent on disk after every flush.
        self._file.swmr_mode = True

    # --- ending -------------------------------------------------------------------

    def finish(self, success: bool | None = None, **attrs: Any) -> Path:
        """Write what is left, fsync, rename atomically; returns the final path."""
        if self._file is None:
            raise EpisodeFileError(f"{self.partial}: writer already finished or discarded")
        if self.frames == 0:
            self.discard()
            raise SchemaError(f"{self.path}: no frames appended; nothing written")
        final_attrs = dict(self.attrs)
        if success is not None:
            final_attrs["success"] = success
        final_attrs.update(attrs)
        final_attrs = normalize_attributes(final_attrs)
        self._write_buffered()  # close() below flushes
        # Changing an existing attribute is allowed in SWMR mode, so the file never
        # leaves it (a kill here still leaves a readable partial).
        for key, value in final_attrs.items():
            if value != self.attrs[key]:
                self._file.attrs[key] = value
        self._file.close()
        self._file = None
        fsync_path(self.partial)
        if self._check_before_commit is not None:
            self._check_before_commit(self.partial)
        try:
            os.link(self.partial, self.path)  # fails rather than overwrite a finished episode
        except FileExistsError as exc:
            raise EpisodeFileError(f"{self.path}: appeared while writing; partial kept at {self.partial}") from exc
        # The episode is committed from here on (the link is the commit): nothing after it may report it lost.
        try:
            os.unlink(self.partial)  # left behind, repair sees it is the same file as the episode and drops it
            fsync_path(self.path.parent)
        except OSError as exc:
            warnings.warn(f"{self.path}: finished, but tidying up after the rename failed ({exc})", DplWarning,
                          stacklevel=2)
        if self._on_finish is not None:
            try:
                self._on_finish(self.path)
            except (DplError, OSError) as exc:
                self.manifest_error = str(exc)
                warnings.warn(f"{self.path}: finished, but not entered into the manifest ({exc}); "
                              f"run dpl repair on its dataset to add it", DplWarning, stacklevel=2)
        return self.path

    def discard(self) -> None:
        """Drop the episode: close and delete the `.partial`."""
        if self._file is not None:
            self._file.close()
            self._file = None
        self.partial.unlink(missing_ok=True)

    def close(self) -> None:
        """Flush and close, keeping the `.partial` (for `dpl repair`)."""
        if self._file is not None:
            if self.frames:
                self.flush()
            self._file.close()
            self._file = None

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        if exc_type is not None:
            self.close()
        elif self._file is not None:
            self.finish()
