"""EpisodeWriter and read_episode: round trips, crash-safe naming, lazy images, flush cadence."""

from __future__ import annotations

import time as walltime
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dpl_data.episode_reader import read_episode
from dpl_data.episode_writer import EpisodeWriter, partial_path
from dpl_data.errors import EpisodeFileError, SchemaError
from dpl_data.synthetic import synthetic_streams

ATTRS = {"task": "towel", "rate_hz": 10.0}


def write(path: Path, streams: dict[str, np.ndarray], **options) -> Path:
    writer = EpisodeWriter(path, ATTRS, **options)
    for i in range(len(streams["time"])):
        writer.append({name: values[i] for name, values in streams.items()})
    return writer.finish(success=True)


def test_round_trip_is_bit_identical(tmp_path):
    streams = synthetic_streams(40, seed=3)
    path = write(tmp_path / "episode_000000.h5", streams, camera_info={"left": {"fovy": 45.0, "pos": [0, 0, 1]}})
    with read_episode(path) as episode:
        assert episode.length == 40
        assert episode.attrs["success"] is True and episode.attrs["task"] == "towel"
        for name, values in streams.items():
            np.testing.assert_array_equal(episode[name], values)
            assert episode[name].dtype == values.dtype
        assert episode.stream_attrs("obs/images/left")["fovy"] == 45.0
        assert episode.streams["obs/ee_pos"].names == ["x", "y", "z"]
        assert episode.cameras == ["left", "right"]


def test_images_load_only_when_asked(tmp_path):
    streams = synthetic_streams(20, seed=1)
    path = write(tmp_path / "episode_000000.h5", streams)
    with read_episode(path) as episode:
        frames = episode.frames("left")
        assert isinstance(frames, h5py.Dataset)  # a handle on disk, not an array in memory
        np.testing.assert_array_equal(frames[7], streams["obs/images/left"][7])


def test_finish_renames_the_partial_and_never_overwrites(tmp_path):
    path = tmp_path / "episode_000000.h5"
    writer = EpisodeWriter(path, ATTRS)
    writer.append({"obs/joints": [0.0, 1.0]}, time=0.0)
    assert partial_path(path).exists() and not path.exists()
    writer.finish()
    assert path.exists() and not partial_path(path).exists()
    with pytest.raises(EpisodeFileError, match="already exists"):
        EpisodeWriter(path, ATTRS)


def test_discard_leaves_nothing(tmp_path):
    path = tmp_path / "episode_000000.h5"
    writer = EpisodeWriter(path, ATTRS)
    writer.append({"obs/joints": [0.0]}, time=0.0)
    writer.discard()
    assert list(tmp_path.iterdir()) == []


def test_refused_frame_changes_nothing(tmp_path):
    writer = EpisodeWriter(tmp_path / "episode_000000.h5", ATTRS)
    writer.append({"obs/joints": [0.0, 0.0]}, time=0.0)
    for bad in ({"obs/joints": [np.nan, 0.0]}, {"obs/joints": [0.0]}, {"obs/ee_pos": [0, 0, 0]}):
        with pytest.raises(SchemaError):
            writer.append(bad, time=1.0)
    with pytest.raises(SchemaError, match="time must increase"):
        writer.append({"obs/joints": [0.0, 0.0]}, time=0.0)
    writer.append({"obs/joints": [1.0, 1.0]}, time=0.1)
    with read_episode(writer.finish()) as episode:
        np.testing.assert_array_equal(episode["obs/joints"], [[0, 0], [1, 1]])


def test_a_reader_sees_frames_within_the_flush_interval(tmp_path):
    """Frames reach the disk at least every flush_interval_s, even if the block is not full."""
    path = tmp_path / "episode_000000.h5"
    writer = EpisodeWriter(path, ATTRS, block_frames=1000, flush_interval_s=0.2)
    writer.append({"obs/joints": [0.0]}, time=0.0)
    walltime.sleep(0.25)
    writer.append({"obs/joints": [1.0]}, time=0.1)
    with read_episode(partial_path(path), partial=True) as partial:
        assert partial.length == 2
        np.testing.assert_array_equal(partial["obs/joints"], [[0.0], [1.0]])
    writer.finish()


def test_finish_without_frames_writes_nothing(tmp_path):
    writer = EpisodeWriter(tmp_path / "episode_000000.h5", ATTRS)
    with pytest.raises(SchemaError, match="no frames"):
        writer.finish()
    assert list(tmp_path.iterdir()) == []


def test_an_unfinished_episode_is_refused_by_the_plain_reader(tmp_path):
    """Another process opening a `.partial` without partial=True gets a one-line hint to repair."""
    import subprocess
    import sys

    path = tmp_path / "episode_000000.h5"
    writer = EpisodeWriter(path, ATTRS, block_frames=1)
    writer.append({"obs/joints": [0.0]}, time=0.0)
    code = ("import sys\nfrom dpl_data.episode_reader import read_episode\n"
            "try:\n    read_episode(sys.argv[1])\nexcept Exception as exc:\n    print(exc)")
    out = subprocess.run([sys.executable, "-c", code, str(partial_path(path))], capture_output=True, text=True)
    assert "dpl repair" in out.stdout
    writer.discard()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    frames=st.integers(1, 70),
    joints=st.integers(1, 9),
    height=st.integers(1, 24),
    width=st.integers(1, 24),
    block=st.integers(1, 40),
    seed=st.integers(0, 2**16),
)
def test_round_trip_over_random_shapes_and_lengths(tmp_path_factory, frames, joints, height, width, block, seed):
    rng = np.random.default_rng(seed)
    streams = {
        "time": np.cumsum(rng.uniform(0.01, 0.2, frames)),
        "obs/joints": rng.normal(0, 3, (frames, joints)).astype(np.float32),
        "obs/gripper": rng.uniform(0, 1, (frames, 1)).astype(np.float32),
        "obs/images/head": rng.integers(0, 256, (frames, height, width, 3), dtype=np.uint8),
    }
    path = tmp_path_factory.mktemp("ep") / "episode_000000.h5"
    write(path, streams, block_frames=block)
    with read_episode(path) as episode:
        assert episode.length == frames
        for name, values in streams.items():
            np.testing.assert_array_equal(episode[name], values)


def test_append_block_checks_the_whole_block_and_keeps_order_with_append(tmp_path):
    streams = synthetic_streams(30, seed=5)
    writer = EpisodeWriter(tmp_path / "episode_000000.h5", ATTRS)
    writer.append({name: values[0] for name, values in streams.items()})
    bad = {name: values[1:10].copy() for name, values in streams.items()}
    bad["obs/joints"][4, 2] = np.inf
    with pytest.raises(SchemaError, match="block frame 4"):
        writer.append_block(bad)
    late = {name: values[1:10] for name, values in streams.items()}
    late["time"] = late["time"] - 5.0
    with pytest.raises(SchemaError, match="time must increase"):
        writer.append_block(late)
    writer.append_block({name: values[1:20] for name, values in streams.items()})
    for i in range(20, 30):
        writer.append({name: values[i] for name, values in streams.items()})
    with read_episode(writer.finish()) as episode:
        for name, values in streams.items():
            np.testing.assert_array_equal(episode[name], values)


def test_flush_if_due_writes_the_frames_of_a_paused_recorder_after_the_interval(tmp_path):
    path = tmp_path / "episode_000000.h5"
    writer = EpisodeWriter(path, ATTRS, block_frames=1000, flush_interval_s=0.2)
    writer.append({"obs/joints": [0.0]}, time=0.0)
    writer.append({"obs/joints": [1.0]}, time=0.1)
    assert writer.flush_if_due() is False and writer.flushed_frames == 0  # not yet due
    walltime.sleep(0.25)  # paused: no frame arrives
    assert writer.flush_if_due() is True and writer.flushed_frames == 2
    with read_episode(partial_path(path), partial=True) as partial:
        np.testing.assert_array_equal(partial["obs/joints"], [[0.0], [1.0]])
    assert writer.flush_if_due() is False  # nothing buffered
    writer.finish()
    assert writer.flush_if_due() is False  # finished: a no-op, not an error
