"""MCAP export and import: exact round trips, files that the mcap package reads, damaged input refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory

from dpl_data.dataset import Dataset
from dpl_data.episode_reader import read_episode
from dpl_data.errors import ConversionError
from dpl_data.mcap_export import CHUNK_SIZE, write_episode_mcap
from dpl_data.mcap_import import JsonDecoderFactory, import_mcap_episode, read_mcap_info

CAMERA_INFO = {"head": {"fovy": 45.0, "pos": [0.1, 0.0, 1.2], "quat": [1.0, 0.0, 0.0, 0.0]}}
MESSAGE_RECORD_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel id, sequence, log and publish time


def smooth_image(h: int, w: int, shift: int) -> np.ndarray:
    """A gradient (JPEG-friendly) frame."""
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([(x * 4 + shift) % 256, (y * 4) % 256, np.full_like(x, 128)], axis=-1).astype(np.uint8)


def make_dataset(root: Path, *, episodes: int = 1, length: int = 6, joints: int = 3, size: tuple[int, int] = (8, 10),
                 smooth: bool = False, seed: int = 0) -> Dataset:
    rng = np.random.default_rng(seed)
    dataset = Dataset.create(root, "stack", 10.0)
    for _ in range(episodes):
        writer = dataset.new_episode({"position": "C", "seed": 7, "success": True},
                                     names={"obs/joints": [f"joint{i}" for i in range(joints)]},
                                     camera_info=CAMERA_INFO)
        for k in range(length):
            image = smooth_image(*size, k) if smooth else rng.integers(0, 256, (*size, 3), dtype=np.uint8)
            writer.append({
                "obs/joints": rng.standard_normal(joints), "obs/gripper": [k % 2], "obs/ee_pos": rng.random(3),
                "action/joints": rng.standard_normal(joints), "action/gripper": [0.5],
                "obs/images/head": image,
            }, time=k / 10.0)
        writer.finish()
    return dataset


def export_first(dataset: Dataset, out: Path, **options: object) -> Path:
    with dataset.open_episode(0) as episode:
        return write_episode_mcap(episode, out, **options)


def assert_same_episode(a: Path, b: Path) -> None:
    with read_episode(a) as x, read_episode(b) as y:
        assert set(x.streams) == set(y.streams)
        for name in x.streams:
            assert x[name].dtype == y[name].dtype, name
            assert x[name].tobytes() == y[name].tobytes(), name
            assert x.stream_attrs(name) == y.stream_attrs(name), name
        assert {k: v for k, v in x.attrs.items() if k != "source"} == \
            {k: v for k, v in y.attrs.items() if k != "source"}


def test_png_round_trip_is_bit_identical(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds")
    mcap = export_first(dataset, tmp_path / "episode_000000.mcap")
    target = Dataset.create(tmp_path / "back", "stack", 10.0)
    result = import_mcap_episode(mcap, target)
    assert result.frames == 6 and result.skipped_topics == {}
    assert result.episode.name == "episode_000000.h5"
    assert_same_episode(dataset.episode_path(dataset.episodes[0]), result.episode)
    with read_episode(result.episode) as episode:
        assert episode.attrs["source"] == "mcap:episode_000000.mcap"


def test_jpeg_is_lossy_but_close(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds", size=(32, 48), smooth=True)
    mcap = export_first(dataset, tmp_path / "e.mcap", jpeg_quality=90)
    result = import_mcap_episode(mcap, Dataset.create(tmp_path / "back", "stack", 10.0))
    with dataset.open_episode(0) as original, read_episode(result.episode) as back:
        a, b = original["obs/images/head"].astype(int), back["obs/images/head"].astype(int)
        assert np.mean(np.abs(a - b)) < 3.0
        assert original["obs/joints"].tobytes() == back["obs/joints"].tobytes()


def test_file_reads_back_with_the_mcap_reader_and_its_decoders(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds")
    mcap = export_first(dataset, tmp_path / "e.mcap")
    with dataset.open_episode(0) as episode:
        joints, ee_pos, time = episode["obs/joints"], episode["obs/ee_pos"], episode["time"]
    with open(mcap, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        images, joint_states = [], []
        for _, channel, _, decoded in reader.iter_decoded_messages(topics=["/camera/head", "/obs/joints"]):
            (images if channel.topic == "/camera/head" else joint_states).append(decoded)
        vectors = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/obs/ee_pos"])]
        times = [json.loads(m.data)["time"] for _, _, m in reader.iter_messages(topics=["/time"])]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        summary = reader.get_summary()
    assert [im.format for im in images] == ["png"] * 6 and images[0].frame_id == "head"
    assert [j.name for j in joint_states[0].joints] == ["joint0", "joint1", "joint2"]
    assert np.array_equal(np.array([[j.position for j in s.joints] for s in joint_states], np.float32), joints)
    assert np.array_equal(np.array([v["values"] for v in vectors], np.float32), ee_pos)
    assert times == time.tolist()
    assert metadata["dpl_episode"]["task"] == "stack" and json.loads(metadata["dpl_episode"]["success"]) is True
    head = json.loads(metadata["dpl_streams"]["obs/images/head"])
    assert head["attrs"]["fovy"] == 45.0 and head["shape"] == [8, 10, 3] and head["topic"] == "/camera/head"
    schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert schemas["/camera/head"] == "foxglove.CompressedImage"
    assert schemas["/action/joints"] == "foxglove.JointStates"
    assert schemas["/obs/gripper"] == "dpl.Vector"
    log_times = [m.log_time for _, _, m in make_reader(open(mcap, "rb")).iter_messages(topics=["/time"])]
    assert np.all(np.diff(log_times) == 100_000_000)  # 10 Hz in nanoseconds


def test_chunks_are_zstd_and_at_most_64_kib_plus_one_message(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds", length=20, size=(64, 64))  # noise: ~12 KiB PNG frames
    mcap = export_first(dataset, tmp_path / "e.mcap")
    with open(mcap, "rb") as f:
        reader = make_reader(f)
        largest = max(len(m.data) for _, _, m in reader.iter_messages()) + MESSAGE_RECORD_OVERHEAD
        chunks = reader.get_summary().chunk_indexes
    assert len(chunks) > 3
    assert all(c.compression == "zstd" for c in chunks)
    assert max(c.uncompressed_size for c in chunks) <= CHUNK_SIZE + largest + 4096  # + schema/channel records


def _copy_with_extra_topic(src: Path, dst: Path) -> None:
    """Rewrite `src` record by record, adding a channel dpl does not know."""
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start()
        for m in reader.iter_metadata():
            writer.add_metadata(m.name, m.metadata)
        schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channel_ids = {cid: writer.register_channel(c.topic, c.message_encoding, schema_ids[c.schema_id], c.metadata)
                       for cid, c in summary.channels.items()}
        extra = writer.register_channel("/debug/notes", "json", 0)
        for _, channel, message in reader.iter_messages(log_time_order=False):
            writer.add_message(channel_ids[channel.id], message.log_time, message.data, message.publish_time)
            if channel.topic == "/time":
                writer.add_message(extra, message.log_time, b'{"note": "hi"}', message.publish_time)
        writer.finish()


def test_unknown_topic_is_reported_and_skipped(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds")
    plain = export_first(dataset, tmp_path / "plain.mcap")
    extra = tmp_path / "episode_000004.mcap"
    _copy_with_extra_topic(plain, extra)
    result = import_mcap_episode(extra, Dataset.create(tmp_path / "back", "stack", 10.0))
    assert result.skipped_topics == {"/debug/notes": 6}
    assert result.episode.name == "episode_000004.h5"
    assert_same_episode(dataset.episode_path(dataset.episodes[0]), result.episode)


@pytest.mark.parametrize("keep", [0.3, 0.6, 0.97])
def test_truncated_mcap_is_refused_and_leaves_no_episode(tmp_path: Path, keep: float) -> None:
    dataset = make_dataset(tmp_path / "ds")
    mcap = export_first(dataset, tmp_path / "e.mcap")
    data = mcap.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * keep)])
    target = Dataset.create(tmp_path / "back", "stack", 10.0)
    with pytest.raises(ConversionError, match=r"cut\.mcap: truncated or corrupt MCAP"):
        import_mcap_episode(cut, target)
    assert Dataset(target.root).episodes == [] and list((target.root / "episodes").iterdir()) == []


def test_corrupt_chunk_is_refused(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds", length=12, size=(32, 32))
    mcap = export_first(dataset, tmp_path / "e.mcap")
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 64] = bytes(64)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(ConversionError, match=r"bad\.mcap: "):
        import_mcap_episode(bad, Dataset.create(tmp_path / "back", "stack", 10.0))


def test_mcap_without_dpl_metadata_is_refused(tmp_path: Path) -> None:
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        writer = Writer(f)
        writer.start()
        channel = writer.register_channel("/x", "json", 0)
        writer.add_message(channel, 0, b"{}", 0)
        writer.finish()
    with pytest.raises(ConversionError, match="not an MCAP written by dpl"):
        read_mcap_info(foreign)


def test_existing_output_is_refused(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds")
    out = tmp_path / "e.mcap"
    out.write_bytes(b"keep")
    with pytest.raises(ConversionError, match="exists already"):
        export_first(dataset, out)
    assert out.read_bytes() == b"keep"


def test_json_decoder_factory_decodes_the_json_channels(tmp_path: Path) -> None:
    mcap = export_first(make_dataset(tmp_path / "ds"), tmp_path / "e.mcap")
    with open(mcap, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        decoded = {c.topic: d for _, c, _, d in reader.iter_decoded_messages()}
    assert set(decoded["/obs/ee_pos"]) == {"values"} and "time" in decoded["/time"]


FLOAT32 = st.floats(width=32, allow_nan=False, allow_infinity=False, allow_subnormal=True)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), length=st.integers(1, 5), joints=st.integers(1, 7),
       height=st.integers(1, 9), width=st.integers(1, 9))
def test_round_trip_property(tmp_path_factory: pytest.TempPathFactory, data: st.DataObject, length: int,
                             joints: int, height: int, width: int) -> None:
    root = tmp_path_factory.mktemp("prop")
    extremes = st.sampled_from([0.0, -0.0, 3.4028235e38, -3.4028235e38, 1.4e-45, -1.17549435e-38, 1.0 / 3.0])
    value = st.one_of(FLOAT32, extremes)
    steps = data.draw(st.lists(st.floats(1e-6, 1e3), min_size=length, max_size=length))
    times = np.cumsum(steps) - steps[0]
    dataset = Dataset.create(root / "ds", "towel", 10.0)
    writer = dataset.new_episode({})
    for k in range(length):
        writer.append({
            "obs/joints": np.array(data.draw(st.lists(value, min_size=joints, max_size=joints)), np.float32),
            "obs/ee_pos": np.array(data.draw(st.lists(value, min_size=3, max_size=3)), np.float32),
            "action/gripper": np.array([data.draw(value)], np.float32),
            "obs/images/left": np.frombuffer(data.draw(st.binary(min_size=height * width * 3,
                                                                 max_size=height * width * 3)),
                                             np.uint8).reshape(height, width, 3),
        }, time=float(times[k]))
    writer.finish()
    mcap = export_first(dataset, root / "episode_000000.mcap")
    result = import_mcap_episode(mcap, Dataset.create(root / "back", "towel", 10.0))
    assert_same_episode(dataset.episode_path(dataset.episodes[0]), result.episode)
