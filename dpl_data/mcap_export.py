"""One episode as one MCAP file that Foxglove shows and `mcap_import` turns back into the same episode.

Why this layout:
- Cameras are `foxglove.CompressedImage` and joint streams `foxglove.JointStates`
  (protobuf, schemas from foxglove-sdk), so Foxglove's image and joint panels
  understand them without any plugin; every other stream is a small JSON
  channel `{"values": [...]}` that the plot panel reads as `/obs/ee_pos.values[0]`.
- The frame times go on their own JSON topic `/time` as float64 seconds: MCAP
  log times are integer nanoseconds, which would not give the `time` stream
  back bit for bit. JSON holds float32 values exactly too (a float32 widened to
  float64 prints as the shortest repr that parses back to the same double).
- The episode's root attributes are the metadata record `dpl_episode`, and what
  the HDF5 file keeps per stream (names, unit, dtype, shape, camera fovy/pos/quat)
  is the metadata record `dpl_streams`, so the file rebuilds the episode alone.
- Chunks are zstd-compressed and at most `CHUNK_SIZE` bytes (plus one message):
  a writer killed mid-episode loses little, and a reader seeks cheaply.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from mcap.writer import CompressionType, Writer

from dpl_data.episode_reader import Episode
from dpl_data.errors import ConversionError
from dpl_data.schema import camera_of, is_image, spec_for

with warnings.catch_warnings():  # foxglove-sdk warns about its deprecated aliases on import
    warnings.simplefilter("ignore", DeprecationWarning)
    from foxglove.messages import CompressedImage, JointState, JointStates, Timestamp

CHUNK_SIZE = 64 * 1024  # bytes, uncompressed; a chunk closes once it passes this
PROFILE = ""  # no ROS profile: the channels are protobuf and JSON
LIBRARY = "dpl mcap_export 1"
TIME_TOPIC = "/time"
CAMERA_TOPIC_PREFIX = "/camera/"
EPISODE_METADATA = "dpl_episode"
STREAMS_METADATA = "dpl_streams"
DATASET_METADATA = "dpl_dataset"
JOINT_STREAMS = ("obs/joints", "action/joints")
PNG = "png"
JPEG = "jpeg"
_NS_PER_S = 1_000_000_000
_MAX_LOG_TIME = 2**64 - 1

TIME_SCHEMA = {
    "title": "dpl.Time",
    "description": "frame time in seconds since the episode's start (float64, exact)",
    "type": "object",
    "properties": {"time": {"type": "number"}},
    "required": ["time"],
}
VECTOR_SCHEMA = {
    "title": "dpl.Vector",
    "description": "one frame of a numeric stream; names and unit are in the channel metadata",
    "type": "object",
    "properties": {"values": {"type": "array", "items": {"type": "number"}}},
    "required": ["values"],
}


def topic_for(stream: str) -> str:
    """'/camera/left' for 'obs/images/left', '/obs/ee_pos' for 'obs/ee_pos', '/time' for 'time'."""
    if is_image(stream):
        return CAMERA_TOPIC_PREFIX + camera_of(stream)
    return "/" + stream


def encode_attributes(attrs: dict[str, Any]) -> dict[str, str]:
    """Root attributes as MCAP metadata (str -> str): strings as they are, other types as JSON.

    Strings stay plain so that a person reading the metadata sees `stack`, not `"stack"`;
    `decode_attributes` knows from the schema which keys are strings.
    """
    return {key: value if isinstance(value, str) else json.dumps(value) for key, value in attrs.items()}


def start_time_ns(created: str) -> int:
    """The episode's start as Unix nanoseconds, from its `created` attribute (0 if unparsable)."""
    try:
        moment = _dt.datetime.fromisoformat(created)
    except ValueError:
        return 0
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=_dt.timezone.utc)
    seconds = moment.timestamp()
    return max(0, int(seconds) * _NS_PER_S)


def stream_names(episode: Episode, stream: str) -> list[str]:
    """The per-dimension labels of a stream, as strings, one per dimension (defaults if the file's are off)."""
    info = episode.streams[stream]
    width = info.shape[-1] if info.shape else 1
    names = [str(n) for n in info.names]
    return names if len(names) == width else spec_for(stream).default_names(width)


@dataclass(frozen=True)
class _Channel:
    stream: str
    channel_id: int
    kind: str  # "time", "joints", "image", "vector"


def _encode_image(rgb: np.ndarray, jpeg_quality: int | None) -> tuple[bytes, str]:
    bgr = np.ascontiguousarray(rgb[..., ::-1])  # OpenCV encodes BGR; the file holds RGB
    if jpeg_quality is None:
        ok, buffer = cv2.imencode(".png", bgr)
        fmt = PNG
    else:
        ok, buffer = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        fmt = JPEG
    if not ok:
        raise ConversionError(f"OpenCV could not encode a {rgb.shape} frame as {fmt}")
    return buffer.tobytes(), fmt


def check_jpeg_quality(jpeg_quality: int | None) -> None:
    """Refuse a JPEG quality outside OpenCV's 1..100 before any file is touched."""
    if jpeg_quality is None:
        return
    if isinstance(jpeg_quality, bool) or not isinstance(jpeg_quality, (int, np.integer)) \
            or not 1 <= int(jpeg_quality) <= 100:
        raise ConversionError(f"jpeg quality must be an integer in 1..100, got {jpeg_quality!r}")


def _register(writer: Writer, episode: Episode, schemas: dict[str, int]) -> list[_Channel]:
    channels = []
    for stream in sorted(episode.streams):
        info = episode.streams[stream]
        meta = {"unit": info.unit, "names": json.dumps(stream_names(episode, stream)), "dpl_stream": stream}
        if stream == "time":
            kind, schema_id, encoding = "time", schemas["time"], "json"
        elif is_image(stream):
            kind, schema_id, encoding = "image", schemas["image"], "protobuf"
        elif stream in JOINT_STREAMS:
            kind, schema_id, encoding = "joints", schemas["joints"], "protobuf"
        else:
            kind, schema_id, encoding = "vector", schemas["vector"], "json"
        channel_id = writer.register_channel(topic_for(stream), encoding, schema_id, meta)
        channels.append(_Channel(stream, channel_id, kind))
    return channels


def _register_schemas(writer: Writer) -> dict[str, int]:
    image, joints = CompressedImage.get_schema(), JointStates.get_schema()
    return {
        "time": writer.register_schema("dpl.Time", "jsonschema", json.dumps(TIME_SCHEMA).encode()),
        "vector": writer.register_schema("dpl.Vector", "jsonschema", json.dumps(VECTOR_SCHEMA).encode()),
        "image": writer.register_schema(image.name, image.encoding, bytes(image.data)),
        "joints": writer.register_schema(joints.name, joints.encoding, bytes(joints.data)),
    }


def _streams_metadata(episode: Episode) -> dict[str, str]:
    out = {}
    for stream, info in sorted(episode.streams.items()):
        attrs = {k: v for k, v in episode.stream_attrs(stream).items() if k not in ("names", "unit")}
        out[stream] = json.dumps({
            "topic": topic_for(stream), "dtype": str(info.dtype), "shape": list(info.shape),
            "names": stream_names(episode, stream), "unit": info.unit, "attrs": attrs,
        })
    return out


def _log_times(time: np.ndarray, start_ns: int) -> list[int]:
    """Integer log times [ns]; clamped into uint64 (the exact times travel on /time)."""
    return [min(_MAX_LOG_TIME, max(0, start_ns + round(float(t) * _NS_PER_S))) for t in time]


def _write_messages(writer: Writer, episode: Episode, channels: list[_Channel], jpeg_quality: int | None) -> None:
    numeric = episode.numeric()
    log_times = _log_times(numeric["time"], start_time_ns(episode.attrs["created"]))
    images = {c.stream: episode.frames(camera_of(c.stream)) for c in channels if c.kind == "image"}
    for k, log_time in enumerate(log_times):
        stamp = Timestamp(log_time // _NS_PER_S, log_time % _NS_PER_S)
        for channel in channels:
            if channel.kind == "time":
                data = json.dumps({"time": float(numeric["time"][k])}).encode()
            elif channel.kind == "vector":
                data = json.dumps({"values": [float(v) for v in numeric[channel.stream][k]]}).encode()
            elif channel.kind == "joints":
                values = numeric[channel.stream][k]
                names = stream_names(episode, channel.stream)
                joints = [JointState(name=n, position=float(v)) for n, v in zip(names, values, strict=True)]
                data = JointStates(timestamp=stamp, joints=joints).encode()
            else:
                payload, fmt = _encode_image(images[channel.stream][k], jpeg_quality)
                camera = camera_of(channel.stream)
                data = CompressedImage(timestamp=stamp, frame_id=camera, data=payload, format=fmt).encode()
            writer.add_message(channel.channel_id, log_time, data, log_time, sequence=k)


def write_episode_mcap(
    episode: Episode,
    out: str | os.PathLike[str],
    *,
    jpeg_quality: int | None = None,
    split: str | None = None,
) -> Path:
    """Write `episode` to the new file `out` (.mcap); returns its path.

    jpeg_quality: None stores frames as PNG (lossless); 1..100 as JPEG of that quality.
    split: the episode's split in its dataset ("train", "valid", ...), kept as the
    metadata record `dpl_dataset` so that importing a directory of MCAPs keeps it.

    The file appears under its name only when complete (written as a hidden
    `.NAME.partial` beside it, then renamed); an existing `out` is refused.
    """
    check_jpeg_quality(jpeg_quality)
    out = Path(out)
    if out.exists():
        raise ConversionError(f"{out}: exists already; MCAP files are never overwritten")
    if not out.parent.is_dir():
        raise ConversionError(f"{out.parent}: no such directory")
    partial = out.with_name("." + out.name + ".partial")
    try:
        stream = open(partial, "xb")
    except FileExistsError as exc:
        raise ConversionError(f"{partial}: exists; another export is writing {out.name}") from exc
    try:
        with stream:
            writer = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
            writer.start(profile=PROFILE, library=LIBRARY)
            # Metadata first: a file cut short still says what it holds.
            writer.add_metadata(EPISODE_METADATA, encode_attributes(episode.attrs))
            writer.add_metadata(STREAMS_METADATA, _streams_metadata(episode))
            if split is not None:
                writer.add_metadata(DATASET_METADATA, {"split": split})
            channels = _register(writer, episode, _register_schemas(writer))
            _write_messages(writer, episode, channels, jpeg_quality)
            writer.finish()
            stream.flush()
            os.fsync(stream.fileno())
        os.link(partial, out)  # fails rather than overwrite a file that appeared meanwhile
    except FileExistsError as exc:
        raise ConversionError(f"{out}: exists already; MCAP files are never overwritten") from exc
    finally:
        partial.unlink(missing_ok=True)
    return out
