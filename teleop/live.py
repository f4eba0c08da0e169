"""`dpl record --live`: the cameras and joint states, live in Foxglove, through foxglove-sdk's WebSocket server.

    live = LiveStream()                    # ws://127.0.0.1:8765, open it in Foxglove
    live.start(manifest_streams)           # {name: {"shape": ..., "dtype": ..., "names": ..., "unit": ...}}
    live.publish(obs, t)                   # once per recorded frame
    live.close()

Topics and messages follow the MCAP export (`dpl_data.mcap_export`), so a
Foxglove layout made for recorded files works live too: each camera is
`/camera/<name>` as `foxglove.CompressedImage` (JPEG), every numeric stream
`/obs/joints`, `/action/ee_pos`, ... a JSON `{"values": [...]}` with its names
and unit in the channel metadata, and `/time` the episode time [s]. Images are
encoded only while a client subscribes, so an unwatched stream costs almost
nothing. The server has its own foxglove Context: it sees only these channels.
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Mapping
from typing import Any

import cv2
import numpy as np

from dpl_data.errors import DplError
from dpl_data.mcap_export import TIME_SCHEMA, TIME_TOPIC, VECTOR_SCHEMA, topic_for
from dpl_data.schema import camera_of, is_image

with warnings.catch_warnings():  # foxglove-sdk warns about its deprecated aliases on import
    warnings.simplefilter("ignore", DeprecationWarning)
    import foxglove
    from foxglove.channels import CompressedImageChannel
    from foxglove.messages import CompressedImage, Timestamp

JPEG_QUALITY = 90
SERVER_NAME = "dpl record"


class LiveStreamError(DplError):
    """The live server could not start (port taken, bad host) or was used before `start`."""


def _timestamp(ns: int) -> Timestamp:
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


class LiveStream:
    """A Foxglove WebSocket server on `host`:`port` (port 0: any free one, see `.port` after start)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765) -> None:
        if not isinstance(port, int) or not 0 <= port <= 65535:
            raise LiveStreamError(f"live stream port must be 0..65535, got {port!r}")
        self.host, self.port = host, port
        self._server: Any = None
        self._context: Any = None
        self._images: dict[str, Any] = {}
        self._vectors: dict[str, Any] = {}
        self._time: Any = None

    def start(self, streams: Mapping[str, dict]) -> None:
        """Start the server and advertise one channel per stream (manifest-style specs), plus /time."""
        if self._server is not None:
            raise LiveStreamError("live stream already started")
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(name=SERVER_NAME, host=self.host, port=self.port,
                                                 context=self._context)
        except Exception as error:  # the Rust side raises RuntimeError/OSError-like errors with the reason
            self._context = None
            raise LiveStreamError(f"cannot serve Foxglove on {self.host}:{self.port} ({error})") from None
        self.port = int(self._server.port)
        for stream, spec in sorted(streams.items()):
            if topic_for(stream) == TIME_TOPIC:
                continue  # the frame time has its own channel below (publish's `t`)
            metadata = {"dpl_stream": stream, "unit": str(spec.get("unit", "")),
                        "names": json.dumps([str(n) for n in spec.get("names", [])])}
            if is_image(stream):
                self._images[stream] = CompressedImageChannel(topic_for(stream), metadata=metadata,
                                                              context=self._context)
            else:
                self._vectors[stream] = foxglove.Channel(topic_for(stream), schema=VECTOR_SCHEMA,
                                                         metadata=metadata, context=self._context)
        self._time = foxglove.Channel(TIME_TOPIC, schema=TIME_SCHEMA, context=self._context)

    @property
    def url(self) -> str:
        """What to open in Foxglove (Open connection, Foxglove WebSocket)."""
        return f"ws://{self.host}:{self.port}"

    def publish(self, obs: Mapping[str, np.ndarray], t: float) -> None:
        """Send one frame: every stream of `obs` that has a channel; `t` is the episode time [s]."""
        if self._server is None:
            raise LiveStreamError("live stream: start() comes before publish()")
        now = time.time_ns()
        self._time.log({"time": float(t)}, log_time=now)
        for stream, channel in self._vectors.items():
            value = obs.get(stream)
            if value is not None:
                channel.log({"values": np.asarray(value, dtype=np.float64).reshape(-1).tolist()}, log_time=now)
        for stream, channel in self._images.items():
            image = obs.get(stream)
            if image is None or not channel.has_sinks():
                continue
            ok, jpeg = cv2.imencode(".jpg", np.ascontiguousarray(image[..., ::-1]),
                                    [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            if ok:
                channel.log(CompressedImage(timestamp=_timestamp(now), frame_id=camera_of(stream),
                                            data=jpeg.tobytes(), format="jpeg"), log_time=now)

    def close(self) -> None:
        """Stop the server; safe to call twice."""
        for channel in [*self._images.values(), *self._vectors.values(), self._time]:
            if channel is not None:
                channel.close()
        self._images, self._vectors, self._time = {}, {}, None
        if self._server is not None:
            self._server.stop()
            self._server = None
        self._context = None

    def __enter__(self) -> LiveStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
