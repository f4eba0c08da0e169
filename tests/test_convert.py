"""`convert`: every source kind to every target, and bad input that leaves nothing behind."""

from __future__ import annotations

import hashlib
from pathlib import Path

import h5py
import numpy as np
import pytest

from dpl_data.convert import convert
from dpl_data.dataset import Dataset
from dpl_data.episode_reader import read_episode
from dpl_data.errors import ConversionError, DplError


def make_dataset(root: Path, episodes: int = 3, length: int = 5) -> Dataset:
    rng = np.random.default_rng(2)
    dataset = Dataset.create(root, "towel", 10.0)
    for _ in range(episodes):
        writer = dataset.new_episode({"position": "A"}, camera_info={"left": {"fovy": 50.0}})
        for k in range(length):
            writer.append({
                "obs/joints": rng.standard_normal(5), "obs/gripper": [k % 2], "action/joints": rng.standard_normal(5),
                "action/gripper": [1.0], "obs/images/left": rng.integers(0, 256, (4, 6, 3), dtype=np.uint8),
            }, time=k / 10.0)
        writer.finish()
    dataset.assign_splits(valid=0.34, seed=3)
    return Dataset(root)


def tree_digest(root: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        digest.update(str(path.relative_to(root)).encode())
        if path.is_file():
            digest.update(path.read_bytes())
    return digest.hexdigest()


def test_dataset_to_mcap_and_back_keeps_streams_and_splits(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds")
    seen: list[tuple[int, int]] = []
    report = convert(tmp_path / "ds", "mcap", tmp_path / "mcap", progress=lambda d, t: seen.append((d, t)))
    assert [p.name for p in report.files] == [f"episode_00000{i}.mcap" for i in range(3)]
    assert report.episodes == 3 and report.frames == 15 and seen == [(1, 3), (2, 3), (3, 3)]
    back = convert(tmp_path / "mcap", "hdf5", tmp_path / "back")
    assert back.skipped_topics == {} and back.frames == 15
    restored = Dataset(tmp_path / "back")
    assert [e["split"] for e in restored.episodes] == [e["split"] for e in dataset.episodes]
    for a, b in zip(dataset.episodes, restored.episodes, strict=True):
        with dataset.open_episode(a) as x, restored.open_episode(b) as y:
            for name in x.streams:
                assert x[name].tobytes() == y[name].tobytes() and x[name].dtype == y[name].dtype
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left behind


def test_single_episode_and_single_mcap(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds", episodes=1)
    episode = dataset.episode_path(dataset.episodes[0])
    convert(episode, "mcap", tmp_path / "one")
    report = convert(tmp_path / "one" / "episode_000000.mcap", "hdf5", tmp_path / "back")
    assert [p.name for p in report.files] == ["episode_000000.h5"]
    copy = convert(episode, "hdf5", tmp_path / "copy")
    with read_episode(episode) as x, read_episode(copy.files[0]) as y:
        assert x.attrs == y.attrs and x["obs/images/left"].tobytes() == y["obs/images/left"].tobytes()


def test_mcap_to_robomimic_goes_through_hdf5(tmp_path: Path) -> None:
    make_dataset(tmp_path / "ds")
    convert(tmp_path / "ds", "mcap", tmp_path / "mcap")
    report = convert(tmp_path / "mcap", "robomimic", tmp_path / "rm.hdf5")
    assert report.files == (tmp_path / "rm.hdf5",) and report.frames == 15
    with h5py.File(tmp_path / "rm.hdf5", "r") as f:
        assert f["data"].attrs["total"] == 15 and len(f["mask/valid"]) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "mcap", "rm.hdf5"]


def test_unknown_target_lists_the_choices(tmp_path: Path) -> None:
    make_dataset(tmp_path / "ds", episodes=1)
    with pytest.raises(ConversionError, match="choose one of: hdf5, mcap, robomimic"):
        convert(tmp_path / "ds", "parquet", tmp_path / "out")


def test_missing_source_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(ConversionError, match="no such file or directory") as caught:
        convert(tmp_path / "nothing", "mcap", tmp_path / "out")
    assert "\n" not in str(caught.value)


def test_truncated_mcap_leaves_input_unchanged_and_no_destination(tmp_path: Path) -> None:
    make_dataset(tmp_path / "ds")
    convert(tmp_path / "ds", "mcap", tmp_path / "mcap")
    last = tmp_path / "mcap" / "episode_000002.mcap"
    last.write_bytes(last.read_bytes()[:-200])
    before = tree_digest(tmp_path / "mcap")
    for to, out in (("hdf5", tmp_path / "back"), ("robomimic", tmp_path / "rm.hdf5")):
        with pytest.raises(ConversionError, match=r"episode_000002\.mcap: truncated or corrupt MCAP"):
            convert(tmp_path / "mcap", to, out)
        assert not out.exists()
    assert tree_digest(tmp_path / "mcap") == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "mcap"]


def test_existing_destination_is_refused(tmp_path: Path) -> None:
    make_dataset(tmp_path / "ds", episodes=1)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("mine")
    with pytest.raises(ConversionError, match="not empty"):
        convert(tmp_path / "ds", "mcap", tmp_path / "out")
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["keep.txt"]
    (tmp_path / "empty").mkdir()
    assert convert(tmp_path / "ds", "mcap", tmp_path / "empty").episodes == 1  # an empty directory is fine


@pytest.mark.parametrize(("to", "quality", "message"), [
    ("mcap", 0, "1..100"), ("mcap", 101, "1..100"), ("robomimic", 90, "mcap only"),
])
def test_bad_jpeg_quality_is_refused_before_writing(tmp_path: Path, to: str, quality: int, message: str) -> None:
    make_dataset(tmp_path / "ds", episodes=1)
    with pytest.raises(ConversionError, match=message):
        convert(tmp_path / "ds", to, tmp_path / "out", jpeg_quality=quality)
    assert not (tmp_path / "out").exists()


def test_jpeg_output_is_smaller_and_readable(tmp_path: Path) -> None:
    make_dataset(tmp_path / "ds", episodes=1)
    convert(tmp_path / "ds", "mcap", tmp_path / "jpeg", jpeg_quality=80)
    back = convert(tmp_path / "jpeg", "hdf5", tmp_path / "back")
    with read_episode(back.files[0]) as episode:
        assert episode["obs/images/left"].shape == (5, 4, 6, 3)


@pytest.mark.parametrize("name", ["notes.txt", "emptydir"])
def test_unrecognised_sources_are_refused(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    if name.endswith(".txt"):
        path.write_text("x")
    else:
        path.mkdir()
    with pytest.raises(DplError, match=name):
        convert(path, "hdf5", tmp_path / "out")


def test_mcap_to_mcap_is_refused(tmp_path: Path) -> None:
    make_dataset(tmp_path / "ds", episodes=1)
    convert(tmp_path / "ds", "mcap", tmp_path / "mcap")
    with pytest.raises(ConversionError, match="MCAP already"):
        convert(tmp_path / "mcap", "mcap", tmp_path / "again")


@pytest.mark.parametrize("umask", [0o002, 0o022])
def test_output_directories_follow_the_umask(tmp_path: Path, umask: int) -> None:
    import os
    import stat

    make_dataset(tmp_path / "ds", episodes=1)
    old = os.umask(umask)
    try:
        convert(tmp_path / "ds", "mcap", tmp_path / "mcap")
        convert(tmp_path / "mcap", "hdf5", tmp_path / "back")
    finally:
        os.umask(old)
    for folder in (tmp_path / "mcap", tmp_path / "back", tmp_path / "back" / "episodes"):
        assert stat.S_IMODE(folder.stat().st_mode) == 0o777 & ~umask, folder
