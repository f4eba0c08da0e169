"""MCAP files written by `mcap_export` back into HDF5 episodes, read as untrusted input.

Why this shape: a file from elsewhere may be cut short, corrupt, or carry topics
we do not know. The metadata (`dpl_episode`, `dpl_streams`) is checked against
the schema before any episode is created; messages are streamed in file order
and assembled into frames (the k-th message of every stream topic is frame k),
so memory holds a few frames, not the file; unknown topics are counted and
skipped; and whatever the `mcap` package raises on a damaged file becomes one
`ConversionError` line naming the file.
"""

from __future__ import annotations

import json
import os
import re
import struct
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import zstandard
from google.protobuf.message import DecodeError
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

from dpl_data.dataset import EPISODES, Dataset, episode_filename
from dpl_data.episode_writer import EpisodeWriter, partial_path
from dpl_data.errors import ConversionError, DplError, SchemaError
from dpl_data.image_headers import jpeg_size, png_size
from dpl_data.input_paths import require_file
from dpl_data.mcap_export import (
    DATASET_METADATA,
    EPISODE_METADATA,
    JOINT_STREAMS,
    STREAMS_METADATA,
)
from dpl_data.schema import ATTRIBUTE_TYPES, camera_of, frame_shape_ok, is_image, normalize_attributes, spec_for

MAX_PENDING_FRAMES = 256  # frames held while waiting for a slow topic; more means the file is not frame-interleaved
_EPISODE_STEM = re.compile(r"^episode_(\d{6,})$")
# What the mcap package, its decompressors and protobuf raise on damaged input.
# (RecursionError: JSON nested deeper than Python's stack, a RuntimeError subclass, listed for the reader.)
# (OverflowError, MemoryError: a damaged record length the reader tries to read.)
_CORRUPT = (McapError, EOFError, struct.error, ValueError, KeyError, IndexError, TypeError,
            zstandard.ZstdError, DecodeError, RuntimeError, RecursionError, OverflowError, MemoryError)
_EXPECTED_SCHEMA = {"time": "dpl.Time", "joints": "foxglove.JointStates", "image": "foxglove.CompressedImage",
                    "vector": "dpl.Vector"}


class JsonDecoderFactory(McapDecoderFactory):
    """Lets `iter_decoded_messages` decode the JSON channels (`mcap` itself ships none for JSON)."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


@dataclass(frozen=True)
class StreamEntry:
    """One stream as `dpl_streams` describes it."""

    name: str
    topic: str
    shape: tuple[int, ...]
    names: list[str]
    unit: str
    attrs: dict[str, Any]

    @property
    def kind(self) -> str:
        if self.name == "time":
            return "time"
        if is_image(self.name):
            return "image"
        return "joints" if self.name in JOINT_STREAMS else "vector"


@dataclass(frozen=True)
class McapInfo:
    """What an MCAP file says about its episode, checked; read without touching the messages."""

    path: Path
    attrs: dict[str, Any]
    streams: dict[str, StreamEntry]
    split: str


@dataclass(frozen=True)
class McapImport:
    """One imported file: where the episode went, its length, and the topics skipped (topic -> messages)."""

    source: Path
    episode: Path
    frames: int
    skipped_topics: dict[str, int] = field(default_factory=dict)


@contextmanager
def _reading(path: Path) -> Iterator[None]:
    """Turn anything a damaged file makes the reader raise into one line naming the file."""
    try:
        yield
    except DplError:
        raise
    except _CORRUPT as exc:
        raise ConversionError(f"{path}: truncated or corrupt MCAP ({exc.__class__.__name__})") from exc


def _decode_attributes(path: Path, raw: dict[str, str]) -> dict[str, Any]:
    attrs: dict[str, Any] = {}
    for key, text in raw.items():
        if key not in ATTRIBUTE_TYPES:
            raise ConversionError(f"{path}: {EPISODE_METADATA}: unknown attribute {key!r}")
        if ATTRIBUTE_TYPES[key] is str:
            attrs[key] = text
        else:
            try:
                attrs[key] = json.loads(text)
            except (json.JSONDecodeError, RecursionError) as exc:
                raise ConversionError(f"{path}: {EPISODE_METADATA}: {key} = {text!r} is not JSON") from exc
            if ATTRIBUTE_TYPES[key] is bool and not isinstance(attrs[key], bool):
                raise ConversionError(f"{path}: {EPISODE_METADATA}: {key} = {text!r} is not true/false")
    try:
        return normalize_attributes(attrs)
    except SchemaError as exc:
        raise ConversionError(f"{path}: {EPISODE_METADATA}: {exc}") from exc


def _attr_value_ok(value: Any, depth: int = 0) -> bool:
    """A camera attribute h5py can store: a string, a number, or a (nested) list of numbers."""
    if depth == 0 and isinstance(value, str):
        return True
    if isinstance(value, (int, float)):
        return depth == 0 or not isinstance(value, bool)
    return isinstance(value, list) and depth < 3 and all(
        not isinstance(v, str) and _attr_value_ok(v, depth + 1) for v in value)


def _decode_stream(path: Path, name: str, text: str) -> StreamEntry:
    where = f"{path}: {STREAMS_METADATA}: {name}"
    try:
        spec = spec_for(name)
        entry = json.loads(text)
    except (SchemaError, json.JSONDecodeError, RecursionError) as exc:
        raise ConversionError(f"{where}: {exc.__class__.__name__ if isinstance(exc, RecursionError) else exc}") from exc
    if not isinstance(entry, dict):
        raise ConversionError(f"{where}: expected a JSON object")
    topic, dtype, shape = entry.get("topic"), entry.get("dtype"), entry.get("shape")
    names, unit, attrs = entry.get("names"), entry.get("unit", spec.unit), entry.get("attrs", {})
    if not isinstance(topic, str) or not topic:
        raise ConversionError(f"{where}: no topic")
    if dtype != str(spec.dtype):
        raise ConversionError(f"{where}: dtype {dtype!r}, expected {spec.dtype}")
    if not isinstance(shape, list) or not all(isinstance(n, int) and not isinstance(n, bool) for n in shape):
        raise ConversionError(f"{where}: shape {shape!r} is not a list of integers")
    problem = frame_shape_ok(spec, tuple(shape))
    if problem:
        raise ConversionError(f"{where}: {problem}")
    width = shape[-1] if shape else 1
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names) or len(names) != width:
        raise ConversionError(f"{where}: names must be {width} strings, got {names!r}")
    if not isinstance(unit, str) or not isinstance(attrs, dict):
        raise ConversionError(f"{where}: unit must be a string and attrs an object")
    for key, value in attrs.items():
        if key in ("names", "unit") or not _attr_value_ok(value):
            raise ConversionError(f"{where}: attribute {key!r} = {value!r} is not a number, string or number list")
    return StreamEntry(name, topic, tuple(shape), names, unit, attrs)


def read_mcap_info(path: str | os.PathLike[str]) -> McapInfo:
    """The episode attributes and stream layout of a dpl MCAP file, checked; refuses foreign files."""
    path = require_file(path, "an .mcap file", ConversionError)
    records: dict[str, dict[str, str]] = {}
    with _reading(path), open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        reader.get_summary()  # a file cut short has no footer: refuse it before anything else
        for metadata in reader.iter_metadata():
            records[metadata.name] = dict(metadata.metadata)
    for required in (EPISODE_METADATA, STREAMS_METADATA):
        if required not in records:
            raise ConversionError(f"{path}: no {required!r} metadata; not an MCAP written by dpl convert")
    attrs = _decode_attributes(path, records[EPISODE_METADATA])
    streams = {name: _decode_stream(path, name, text) for name, text in records[STREAMS_METADATA].items()}
    if "time" not in streams or not any(name.startswith("obs/") for name in streams):
        raise ConversionError(f"{path}: {STREAMS_METADATA} must list 'time' and at least one obs/* stream")
    topics = [entry.topic for entry in streams.values()]
    if len(set(topics)) != len(topics):
        raise ConversionError(f"{path}: {STREAMS_METADATA}: two streams share a topic")
    split = records.get(DATASET_METADATA, {}).get("split", "train")
    return McapInfo(path, attrs, streams, split)


def _decode_image(path: Path, entry: StreamEntry, message: Any, frame: int) -> np.ndarray:
    where = f"{path}: {entry.topic} frame {frame}"
    if message.format not in ("png", "jpeg", "jpg"):
        raise ConversionError(f"{where}: image format {message.format!r}; dpl reads png or jpeg")
    data = bytes(message.data)
    size = png_size(data) if message.format == "png" else jpeg_size(data)
    if size is None:  # no header we can read: decoding it could allocate whatever it claims
        raise ConversionError(f"{where}: not a {message.format} image (no readable header)")
    if size != entry.shape[:2]:
        raise ConversionError(f"{where}: image is {size[0]}x{size[1]}, stream is {entry.shape[0]}x{entry.shape[1]}")
    bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ConversionError(f"{where}: undecodable {message.format} image")
    if bgr.shape != entry.shape:
        raise ConversionError(f"{where}: image shape {bgr.shape}, stream is {entry.shape}")
    return np.ascontiguousarray(bgr[..., ::-1])


def _value(path: Path, entry: StreamEntry, message: Any, frame: int) -> Any:
    """One frame of `entry` from a decoded message (shape and dtype are checked by the writer)."""
    where = f"{path}: {entry.topic} frame {frame}"
    if entry.kind == "image":
        return _decode_image(path, entry, message, frame)
    if entry.kind == "joints":
        try:
            return [joint.position for joint in message.joints]
        except AttributeError as exc:  # a schema named foxglove.JointStates that lacks the fields
            raise ConversionError(f"{where}: not a JointStates message ({exc})") from exc
    key = "time" if entry.kind == "time" else "values"
    if not isinstance(message, dict) or key not in message:
        raise ConversionError(f"{where}: JSON message without {key!r}")
    return message[key]


def _index_for(path: Path, dataset: Dataset, index: int | None) -> int:
    """Keep the episode number of `episode_000003.mcap` where that number is free in `dataset`."""
    if index is not None:
        return index
    match = _EPISODE_STEM.match(path.stem)
    if match:
        final = dataset.root / EPISODES / episode_filename(int(match.group(1)))
        if not final.exists() and not partial_path(final).exists():
            return int(match.group(1))
    return dataset.next_index()


class _FrameAssembler:
    """Gathers the k-th message of every stream topic into frame k and hands complete frames on."""

    def __init__(self, path: Path, streams: dict[str, StreamEntry], sink: Callable[[dict[str, Any]], None]) -> None:
        self.path, self.streams, self.sink = path, streams, sink
        self.counts = {name: 0 for name in streams}
        self.pending: dict[int, dict[str, Any]] = {}
        self.written = 0

    def add(self, name: str, value: Any) -> None:
        frame = self.counts[name]
        self.counts[name] += 1
        self.pending.setdefault(frame, {})[name] = value
        while len(self.pending.get(self.written, ())) == len(self.streams):
            self.sink(self.pending.pop(self.written))
            self.written += 1
        if len(self.pending) > MAX_PENDING_FRAMES:
            raise ConversionError(f"{self.path}: topics are not interleaved frame by frame "
                                  f"(more than {MAX_PENDING_FRAMES} frames incomplete)")

    def check_complete(self) -> None:
        if self.pending or self.written == 0:
            counts = ", ".join(f"{self.streams[n].topic} {c}" for n, c in sorted(self.counts.items()))
            raise ConversionError(f"{self.path}: topics hold different numbers of frames: {counts}")


def import_mcap_episode(
    path: str | os.PathLike[str],
    dataset: Dataset,
    *,
    info: McapInfo | None = None,
    index: int | None = None,
) -> McapImport:
    """Write the episode in MCAP file `path` into `dataset` (as episode `index`, else the file's number).

    Streams come back exactly: numbers bit for bit, PNG frames pixel for pixel
    (JPEG frames as decoded). The root attributes are kept, except `source`,
    which becomes "mcap:FILE". Topics that `dpl_streams` does not list are
    skipped and reported. On any error the new episode is discarded.
    """
    path = Path(path)
    info = info or read_mcap_info(path)
    by_topic = {entry.topic: entry for entry in info.streams.values()}
    attrs = {**info.attrs, "source": f"mcap:{path.name}"}
    names = {name: entry.names for name, entry in info.streams.items()}
    cameras = {camera_of(name): entry.attrs for name, entry in info.streams.items() if is_image(name)}
    final = dataset.root / EPISODES / episode_filename(_index_for(path, dataset, index))
    skipped: dict[str, int] = {}
    writer = EpisodeWriter(final, attrs, names=names, camera_info=cameras,
                           on_finish=lambda p: dataset.add_episode(p, split=info.split),
                           check_before_commit=dataset.check_fits)
    try:
        assembler = _FrameAssembler(path, info.streams, writer.append)
        decoders = {"protobuf": ProtobufDecoderFactory(), "json": JsonDecoderFactory()}
        cache: dict[int, Callable[[bytes], Any]] = {}
        with _reading(path), open(path, "rb") as stream:
            for schema, channel, message in make_reader(stream, validate_crcs=True).iter_messages(log_time_order=False):
                entry = by_topic.get(channel.topic)
                if entry is None:
                    skipped[channel.topic] = skipped.get(channel.topic, 0) + 1
                    continue
                decode = cache.get(channel.id)
                if decode is None:
                    decode = _decoder(path, entry, schema, channel.message_encoding, decoders)
                    cache[channel.id] = decode
                frame = assembler.counts[entry.name]
                try:
                    assembler.add(entry.name, _value(path, entry, decode(message.data), frame))
                except SchemaError as exc:
                    raise ConversionError(f"{path}: {entry.topic} frame {frame}: {exc}") from exc
        assembler.check_complete()
        episode = writer.finish()
    except BaseException:
        writer.discard()
        raise
    return McapImport(path, episode, assembler.written, skipped)


def _decoder(path: Path, entry: StreamEntry, schema: Schema | None, encoding: str,
             factories: dict[str, McapDecoderFactory]) -> Callable[[bytes], Any]:
    expected = _EXPECTED_SCHEMA[entry.kind]
    found = schema.name if schema is not None else "none"
    if found != expected or encoding not in factories:
        raise ConversionError(f"{path}: topic {entry.topic}: schema {found!r} ({encoding}), expected {expected!r}")
    decode = factories[encoding].decoder_for(encoding, schema)
    if decode is None:
        raise ConversionError(f"{path}: topic {entry.topic}: no decoder for {encoding} with schema {found!r}")
    return decode
