"""`--live`: a WebSocket client on loopback gets the advertised channels, subscribes and receives frames."""

from __future__ import annotations

import base64
import json
import struct
import time
from contextlib import ExitStack

import cv2
import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import connect

from teleop.live import LiveStream, LiveStreamError
from teleop.scenes import make_scene

# foxglove-sdk 0.30 speaks "foxglove.sdk.v1" and refuses the older "foxglove.websocket.v1" with HTTP 400;
# a client offers both, as the Foxglove app does, and the server picks its own.
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


@pytest.fixture(scope="module")
def frame():
    scene = make_scene("stack")
    obs = scene.reset("C", 0)
    streams = {name: {"shape": list(v.shape), "dtype": str(v.dtype),
                      "names": list(scene.joint_names) if name == "obs/joints" else [],
                      "unit": "rad" if name == "obs/joints" else ""}
               for name, v in obs.items()}
    scene.close()
    return streams, obs


def _decoder(channel: dict):
    """A protobuf message class built from the schema the server advertised (a FileDescriptorSet)."""
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def _receive(ws, subscriptions: dict[int, str], wanted: set[str], timeout_s: float = 5.0) -> dict[str, bytes]:
    got: dict[str, bytes] = {}
    deadline = time.monotonic() + timeout_s
    while wanted - set(got) and time.monotonic() < deadline:
        try:
            message = ws.recv(timeout=max(deadline - time.monotonic(), 0.0))
        except TimeoutError:
            break
        if isinstance(message, bytes) and message[0] == MESSAGE_DATA:
            subscription, _log_time_ns = struct.unpack_from("<IQ", message, 1)
            got[subscriptions[subscription]] = message[13:]
    return got


def test_client_receives_the_advertised_channels_and_a_frame(frame):
    streams, obs = frame
    with LiveStream(port=0) as live:
        live.start(streams)
        assert live.url.startswith("ws://127.0.0.1:") and live.port > 0
        with connect(live.url, subprotocols=SUBPROTOCOLS, open_timeout=5) as ws:
            assert ws.subprotocol == "foxglove.sdk.v1"
            assert json.loads(ws.recv(timeout=5))["op"] == "serverInfo"
            advertise = json.loads(ws.recv(timeout=5))
            assert advertise["op"] == "advertise"
            channels = {c["topic"]: c for c in advertise["channels"]}
            assert set(channels) == {"/camera/head", "/obs/joints", "/obs/gripper", "/obs/ee_pos", "/time"}
            assert channels["/camera/head"]["schemaName"] == "foxglove.CompressedImage"
            assert channels["/obs/joints"]["encoding"] == "json"
            assert json.loads(channels["/obs/joints"]["metadata"]["names"]) == ["shoulder", "elbow", "wrist"]
            subscriptions = dict(enumerate(channels))
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": k, "channelId": channels[topic]["id"]} for k, topic in subscriptions.items()]}))
            got: dict[str, bytes] = {}
            for step in range(50):  # the subscription lands asynchronously: publish until frames arrive
                live.publish(obs, 0.1 * step)
                got.update(_receive(ws, subscriptions, set(channels) - set(got), timeout_s=0.2))
                if len(got) == len(channels):
                    break
    assert set(got) == set(channels)
    joints = json.loads(got["/obs/joints"])["values"]
    assert joints == pytest.approx(obs["obs/joints"].tolist())
    assert json.loads(got["/time"])["time"] == pytest.approx(0.1 * step)
    image = _decoder(channels["/camera/head"]).FromString(got["/camera/head"])
    assert image.format == "jpeg" and image.frame_id == "head"
    decoded = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    assert decoded.shape == obs["obs/images/head"].shape
    assert np.abs(decoded.astype(int) - obs["obs/images/head"]).mean() < 4  # JPEG at quality 90


def test_images_are_not_encoded_without_a_subscriber(frame, monkeypatch):
    streams, obs = frame
    encoded = []
    monkeypatch.setattr("teleop.live.cv2.imencode", lambda *a, **k: encoded.append(a) or (False, None))
    with LiveStream(port=0) as live:
        live.start(streams)
        live.publish(obs, 0.0)
    assert encoded == []


def test_a_taken_port_is_one_error(frame):
    streams, _ = frame
    with LiveStream(port=0) as first:
        first.start(streams)
        with pytest.raises(LiveStreamError, match=f"cannot serve Foxglove on 127.0.0.1:{first.port}"):
            LiveStream(port=first.port).start(streams)


def test_publish_before_start_is_refused():
    with pytest.raises(LiveStreamError, match="start"):
        LiveStream(port=0).publish({}, 0.0)


def test_a_recording_session_streams_its_frames_to_a_client(tmp_path):
    from teleop.devices import make_device
    from teleop.recorder import RecordConfig, record

    live = LiveStream(port=0)
    client: dict = {}

    with ExitStack() as closing:
        def progress(status) -> None:  # the recorder's callback: a viewer joins once the stream is up
            if status.state == "recording" and status.frame == 1 and "ws" not in client:
                ws = closing.enter_context(connect(live.url, subprotocols=SUBPROTOCOLS, open_timeout=5,
                                                   close_timeout=1))
                ws.recv(timeout=5)
                advertised = json.loads(ws.recv(timeout=5))["channels"]
                channels = {c["topic"]: c for c in advertised}
                ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": 0, "channelId": channels["/action/ee_pos"]["id"]},
                    {"id": 1, "channelId": channels["/camera/head"]["id"]}]}))
                client.update(ws=ws, channels=channels, topics=[c["topic"] for c in advertised])

        closing.callback(live.close)  # runs first: the server goes, so the client's close is quick
        config = RecordConfig(task="stack", dataset_dir=tmp_path / "stack", episodes=1, positions=("C",),
                              episode_time_s=1.0, realtime=True)
        report = record(config, make_device("script"), live=live, progress=progress)
        got = _receive(client["ws"], {0: "/action/ee_pos", 1: "/camera/head"}, {"/action/ee_pos", "/camera/head"})
    assert len(report.saved) == 1
    assert {"/obs/joints", "/camera/head", "/action/joints", "/time"} <= set(client["channels"])
    # one channel per topic: the recorder's "time" spec does not become a second /time
    assert len(client["topics"]) == len(set(client["topics"]))
    assert client["channels"]["/time"]["schemaName"] == "dpl.Time"
    assert len(json.loads(got["/action/ee_pos"])["values"]) == 3
    assert _decoder(client["channels"]["/camera/head"]).FromString(got["/camera/head"]).format == "jpeg"
