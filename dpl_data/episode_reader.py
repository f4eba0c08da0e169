"""Reading episode files: checked on open, lazy for images.

Opening checks the structure (format, attributes, stream names, dtypes, equal
lengths), that the file can hold what its streams declare, and the contract
every reader shares (at least one frame, `time` strictly increasing; `time` is
read once, on open); other numeric streams are checked for NaN/Inf when
loaded; images stay on disk until asked for, frame by frame or whole.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from dpl_data.errors import DplError, EpisodeFileError, SchemaError
from dpl_data.input_paths import require_file
from dpl_data.schema import (
    ATTRIBUTE_TYPES,
    FORMAT_VERSION,
    camera_of,
    check_layout,
    is_image,
    normalize_attributes,
    spec_for,
)

# What h5py raises when the HDF5 library meets damaged metadata or data (it maps the library's error
# classes onto these); inside the reader they mean a corrupt file, never a bug of ours (those are DplErrors).
HDF5_LIBRARY_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError)


@contextmanager
def hdf5_errors_name(path: Path) -> Iterator[None]:
    """Turn what a damaged file makes h5py raise into one EpisodeFileError naming the file."""
    try:
        yield
    except DplError:
        raise
    except HDF5_LIBRARY_ERRORS as exc:
        raise EpisodeFileError(f"{path}: corrupt HDF5 file ({exc.__class__.__name__}: {exc})") from exc


class StreamInfo:
    """What a stream holds, read from the file without loading it.

    shape and dtype are read on open, through h5py's low-level dataset handle
    (the high-level `h5py.Dataset` costs as much again to build and to read
    through, so it is made only for those who ask for `dataset`); names and
    unit (HDF5 attributes, ~30 us each) only when asked, since most readers never need them.
    """

    def __init__(self, name: str, dataset_id: h5py.h5d.DatasetID, shape: tuple[int, ...], dtype: np.dtype,
                 path: Path | None = None) -> None:
        self.name = name
        self.path = path  # the episode file, for error messages
        self.frames = int(shape[0])
        self.shape: tuple[int, ...] = tuple(shape[1:])  # per frame
        self.dtype: np.dtype = dtype
        self._id = dataset_id
        self._dataset: h5py.Dataset | None = None
        self._names: list[str] | None = None
        self._unit: str | None = None

    @property
    def dataset(self) -> h5py.Dataset:
        """The open HDF5 dataset; data is read only when indexed (`[k]`, `[a:b]`)."""
        if self._dataset is None:
            self._dataset = h5py.Dataset(self._id)
        return self._dataset

    def read(self) -> np.ndarray:
        """The whole stream (frames, *shape), by one low-level read into a new array."""
        array = np.empty((self.frames, *self.shape), dtype=self.dtype)
        if array.size:
            self._id.read(h5py.h5s.ALL, h5py.h5s.ALL, array)
        return array

    @property
    def names(self) -> list[str]:
        if self._names is None:
            width = self.shape[-1] if self.shape else 1
            with hdf5_errors_name(self.path or Path("?")):
                raw = self.dataset.attrs.get("names")
                names = decode_attribute(raw) if raw is not None else spec_for(self.name).default_names(width)
            self._names = [str(n) for n in names] if isinstance(names, list) else [str(names)]
        return self._names

    @property
    def unit(self) -> str:
        if self._unit is None:
            with hdf5_errors_name(self.path or Path("?")):
                raw = self.dataset.attrs.get("unit")
                self._unit = str(decode_attribute(raw)) if raw is not None else spec_for(self.name).unit
        return self._unit

    def __repr__(self) -> str:
        return f"StreamInfo({self.name!r}, shape={self.shape}, dtype={self.dtype})"


def decode_attribute(value: Any) -> Any:
    """An HDF5 attribute as plain Python: bytes to str, numpy scalars and arrays to Python values."""
    if isinstance(value, bytes):
        return value.decode()  # UnicodeDecodeError (a ValueError) if not UTF-8
    if isinstance(value, str):
        value.encode()  # h5py hands undecodable bytes over as surrogates: refuse them here, not in an exporter
        return value
    if isinstance(value, np.ndarray):
        return [decode_attribute(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    return value


class Episode:
    """One open episode file. Use as a context manager, or call `close()`."""

    def __init__(self, path: Path, file: h5py.File) -> None:
        self.path = path
        self._file = file
        found = _format_version(file)
        if found != FORMAT_VERSION:
            raise EpisodeFileError(f"{self.path}: not a dpl episode (dpl_format {found}, expected {FORMAT_VERSION})")
        self._attrs: dict[str, Any] | None = None
        self.streams = self._read_streams()
        self.length = self.streams["time"].frames
        file_size = os.fstat(file.id.get_vfd_handle()).st_size
        for info in self.streams.values():
            check_stored_extent(self.path, info, file_size)
        self._time = self._checked_time()

    @property
    def attrs(self) -> dict[str, Any]:
        """The root attributes, read and checked on first use (12 HDF5 attribute reads cost
        about as much as loading a small episode's data, and a data loader never needs them)."""
        if self._attrs is None:
            with hdf5_errors_name(self.path):
                raw = {key: decode_attribute(value) for key, value in self._file.attrs.items()}
            try:
                self._attrs = normalize_attributes({k: v for k, v in raw.items() if k in ATTRIBUTE_TYPES})
            except SchemaError as exc:
                raise EpisodeFileError(f"{self.path}: {exc}") from exc
        return self._attrs

    def _read_streams(self) -> dict[str, StreamInfo]:
        # One low-level visit gives every object's name and type; low-level handles cost a
        # fraction of `file[name]`, which repeats the path lookup and builds a Python wrapper.
        visited: list[tuple[bytes, int]] = []
        h5py.h5o.visit(self._file.id, lambda name, info: visited.append((name, info.type)), info=True)
        found = {name.decode(): h5py.h5o.open(self._file.id, name)
                 for name, kind in visited if kind == h5py.h5o.TYPE_DATASET}
        if "time" not in found:
            raise EpisodeFileError(f"{self.path}: missing stream 'time'")
        if not any(name.startswith("obs/") for name in found):
            raise EpisodeFileError(f"{self.path}: missing streams: no obs/* stream")
        try:
            layouts = {name: (dataset_id.shape, dataset_id.dtype) for name, dataset_id in found.items()}
        except (TypeError, ValueError) as exc:  # a datatype numpy has no equivalent for
            raise EpisodeFileError(f"{self.path}: a stream of an unsupported HDF5 datatype ({exc})") from exc
        time_shape = layouts["time"][0]
        if len(time_shape) != 1:
            raise EpisodeFileError(f"{self.path}: time must be 1-D, got shape {time_shape}")
        streams = {}
        for name, dataset_id in found.items():
            shape, dtype = layouts[name]
            _check_layout(self.path, name, dtype, shape, time_shape[0])
            streams[name] = StreamInfo(name, dataset_id, shape, dtype, self.path)
        return streams

    def _checked_time(self) -> np.ndarray:
        """The episode contract every reader relies on: at least one frame, time finite and strictly increasing."""
        if self.length == 0:
            raise EpisodeFileError(f"{self.path}: no frames (an episode holds at least one)")
        time = self._read("time")
        # Strictly increasing with finite ends means finite throughout (a NaN fails the comparison).
        if not (math.isfinite(time[0]) and math.isfinite(time[-1])):
            raise EpisodeFileError(f"{self.path}: time holds NaN or Inf")
        increasing = np.diff(time) > 0
        if not increasing.all():
            k = int(np.argmin(increasing)) + 1
            raise EpisodeFileError(f"{self.path}: time must increase: frame {k} at {time[k]} s after {time[k - 1]} s")
        return time

    def _read(self, name: str) -> np.ndarray:
        with hdf5_errors_name(self.path):
            return self.streams[name].read()

    # --- access -------------------------------------------------------------------

    @property
    def cameras(self) -> list[str]:
        return sorted(camera_of(n) for n in self.streams if is_image(n))

    @property
    def numeric_streams(self) -> list[str]:
        return sorted(n for n in self.streams if not is_image(n))

    def __contains__(self, name: str) -> bool:
        return name in self.streams

    def __getitem__(self, name: str) -> np.ndarray:
        """A whole stream, loaded and checked (images too: prefer `frames()` for those)."""
        if name not in self.streams:
            raise EpisodeFileError(f"{self.path}: no stream {name!r}; streams: {', '.join(sorted(self.streams))}")
        if name == "time":
            return self._time.copy()  # read and checked on open
        array = self._read(name)  # its layout was checked on open; only the values are left
        if not is_image(name) and not np.isfinite(array).all():
            raise EpisodeFileError(f"{self.path}: {name}: holds NaN or Inf")
        return array

    def frames(self, camera: str) -> h5py.Dataset:
        """The lazy image stream of `camera`: index it (`[k]`, `[a:b]`) to read frames."""
        name = f"obs/images/{camera}"
        if name not in self.streams:
            raise EpisodeFileError(f"{self.path}: no camera {camera!r}; cameras: {', '.join(self.cameras) or 'none'}")
        return self.streams[name].dataset

    def stream_attrs(self, name: str) -> dict[str, Any]:
        """The HDF5 attributes of one stream (names, unit, camera fovy/pos/quat)."""
        if name not in self.streams:
            raise EpisodeFileError(f"{self.path}: no stream {name!r}")
        with hdf5_errors_name(self.path):
            return {key: decode_attribute(value) for key, value in self.streams[name].dataset.attrs.items()}

    def numeric(self) -> dict[str, np.ndarray]:
        """Every non-image stream, loaded."""
        return {name: self[name] for name in self.numeric_streams}

    def size_bytes(self) -> int:
        return os.path.getsize(self.path)

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> Episode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_LAYOUTS_SEEN: set[tuple[str, str, tuple[int, ...]]] = set()  # (name, dtype, frame shape) that passed check_layout


def _check_layout(path: Path, name: str, dtype: np.dtype, shape: tuple[int, ...], length: int) -> None:
    """check_layout, remembered per (name, dtype, frame shape): a loader opens thousands of files of a few layouts."""
    key = (name, dtype.str, tuple(shape[1:]))
    try:
        if key not in _LAYOUTS_SEEN or len(shape) == 0:
            check_layout(name, dtype, shape, length)
            if len(_LAYOUTS_SEEN) < 4096:
                _LAYOUTS_SEEN.add(key)
        elif shape[0] != length:
            raise SchemaError(f"{name}: {shape[0]} frames, but time has {length}")
    except SchemaError as exc:
        raise EpisodeFileError(f"{path}: {exc}") from exc


# Deflate's largest possible ratio is about 1032:1 (LZF's is lower): no filtered dataset in a file of
# N bytes can hold more than this many times N bytes of data.
MAX_COMPRESSION_RATIO = 1100


def frames_the_file_holds(stream: h5py.Dataset | StreamInfo, file_size: int) -> int:
    """The most frames of a dataset (or of a stream whose layout was read already) that a file of
    `file_size` bytes can hold: its real extent, not its claim."""
    if isinstance(stream, StreamInfo):
        frames, frame_shape, dtype, dataset_id = stream.frames, stream.shape, stream.dtype, stream._id
    else:
        frames, frame_shape, dtype, dataset_id = stream.shape[0], stream.shape[1:], stream.dtype, stream.id
    frame_bytes = max(math.prod(frame_shape) * dtype.itemsize, 1)  # Python ints: no overflow, 10x cheaper than np
    if frames * frame_bytes <= file_size:
        return int(frames)  # the common case, decided without reading the filter list
    filtered = dataset_id.get_create_plist().get_nfilters() > 0
    return int(file_size * (MAX_COMPRESSION_RATIO if filtered else 1) // frame_bytes)


def check_stored_extent(path: Path, info: StreamInfo, file_size: int) -> None:
    """Refuse a stream whose declared size the file cannot hold, before anything allocates it.

    A forged or damaged file can declare 2**31 frames in a few KB (chunks never
    written read back as the fill value): reading it would allocate the whole
    declared size. Uncompressed data cannot exceed the file's size; compressed
    data cannot exceed it by more than MAX_COMPRESSION_RATIO.
    """
    holds = frames_the_file_holds(info, file_size)
    if info.frames > holds:
        raise EpisodeFileError(f"{path}: {info.name} declares {info.frames} frames, more than the "
                               f"{file_size}-byte file holds (at most {holds})")


def _format_version(file: h5py.File) -> Any:
    """The root attribute `dpl_format`, read through the low-level API (a quarter of the high-level cost)."""
    try:
        attribute = h5py.h5a.open(file.id, b"dpl_format")
    except KeyError:
        return "none"
    if attribute.shape != () or attribute.dtype.kind not in "iu":
        return decode_attribute(file.attrs["dpl_format"])  # not a dpl integer: let the message quote it
    value = np.empty((), dtype=attribute.dtype)
    attribute.read(value)
    return int(value)


def read_episode(path: str | os.PathLike[str], *, partial: bool = False) -> Episode:
    """Open an episode file; `partial=True` opens a `.partial` left by a killed writer (SWMR read)."""
    path = require_file(path, "an episode file", EpisodeFileError)
    try:
        if partial:
            file = h5py.File(path, "r", libver="latest", swmr=True)
        else:
            file = h5py.File(path, "r")
    except HDF5_LIBRARY_ERRORS as exc:
        reason = "still open for writing (a .partial? run dpl repair)" if "already open" in str(exc) else \
            "not a readable HDF5 file (truncated or corrupt)"
        raise EpisodeFileError(f"{path}: {reason}") from exc
    try:
        with hdf5_errors_name(path):
            return Episode(path, file)
    except BaseException:
        file.close()
        raise
