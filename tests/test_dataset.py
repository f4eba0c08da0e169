"""The dataset directory: manifest from the episode files, lock, splits, untrusted paths."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dpl_data.dataset import MANIFEST, Dataset
from dpl_data.errors import DatasetError


def test_finished_episodes_enter_the_manifest(synthetic_dataset):
    entries = synthetic_dataset.episodes
    assert [e["file"] for e in entries] == [f"episodes/episode_00000{i}.h5" for i in range(3)]
    assert [e["position"] for e in entries] == ["A", "C", "E"]
    assert all(e["length"] == 30 and e["success"] for e in entries)
    streams = synthetic_dataset.manifest["streams"]
    assert streams["obs/images/left"]["shape"] == [64, 64, 3]
    assert streams["obs/joints"]["unit"] == "rad"


def test_rebuild_reproduces_the_manifest_and_keeps_added_keys(synthetic_dataset):
    synthetic_dataset.update(stereo={"overlap_columns": 41})
    before = json.loads((synthetic_dataset.root / MANIFEST).read_text())
    (synthetic_dataset.root / MANIFEST).write_text("{ truncated")
    rebuilt = Dataset.rebuild(synthetic_dataset.root)
    assert rebuilt.manifest["episodes"] == before["episodes"]
    assert rebuilt.manifest["streams"] == before["streams"]
    # a corrupt manifest cannot say what was added; an intact one keeps it
    synthetic_dataset.update(stereo={"overlap_columns": 41})
    assert Dataset.rebuild(synthetic_dataset.root).manifest["stereo"] == {"overlap_columns": 41}


def test_a_second_writer_waits_for_the_lock_and_gives_up_after_its_timeout(synthetic_dataset):
    import time

    other = Dataset(synthetic_dataset.root)
    other.lock_timeout_s = 0.3
    with synthetic_dataset.lock():
        started = time.monotonic()
        with pytest.raises(DatasetError, match="another process has held .lock for over 0.3 s"):
            other.update(normalization={})
        assert 0.3 <= time.monotonic() - started < 2.0
    other.update(normalization={"ok": 1})  # free again: it goes through
    assert Dataset(synthetic_dataset.root).manifest["normalization"] == {"ok": 1}
    other.update(normalization={"obs/joints": [0, 1]})
    assert Dataset(synthetic_dataset.root).manifest["normalization"] == {"obs/joints": [0, 1]}


def test_manifest_paths_that_leave_the_dataset_are_refused(synthetic_dataset):
    with pytest.raises(DatasetError, match="leaves the dataset"):
        synthetic_dataset.episode_path("../../etc/passwd")
    with pytest.raises(DatasetError, match="leaves the dataset"):
        synthetic_dataset.open_episode({"file": "/etc/passwd"})


def test_splits_are_stratified_by_position_and_reproducible(tmp_path):
    from dpl_data.synthetic import make_synthetic_dataset

    dataset = make_synthetic_dataset(tmp_path / "ds", episodes=30, frames=3, cameras={})
    counts = dataset.assign_splits(valid=0.2, test=0.1, seed=7)
    assert counts == {"train": 21, "valid": 6, "test": 3}
    by_position = {}
    for entry in dataset.episodes:
        by_position.setdefault(entry["position"], []).append(entry["split"])
    for splits in by_position.values():
        assert splits.count("valid") == 2 and splits.count("test") == 1
    first = [e["split"] for e in dataset.episodes]
    dataset.assign_splits(valid=0.2, test=0.1, seed=7)
    assert [e["split"] for e in Dataset(dataset.root).episodes] == first


def test_episodes_of_another_task_or_shape_are_refused(synthetic_dataset):
    writer = synthetic_dataset.new_episode({"task": "stack"})
    writer.append({"obs/joints": np.zeros(8)}, time=0.0)
    with pytest.raises(DatasetError, match="task 'stack'"):
        writer.finish()
    assert len(Dataset(synthetic_dataset.root).episodes) == 3


def test_create_refuses_an_existing_dataset(synthetic_dataset):
    with pytest.raises(DatasetError, match="exists already"):
        Dataset.create(synthetic_dataset.root, "towel", 10.0)


def test_two_writers_get_different_episode_numbers(synthetic_dataset):
    first = synthetic_dataset.new_episode({"position": "A"})
    second = Dataset(synthetic_dataset.root).new_episode({"position": "C"})
    assert first.path != second.path
    for writer in (second, first):
        writer.append({"obs/joints": np.zeros(8), "obs/gripper": [0.0], "obs/ee_pos": [0, 0, 0],
                       "action/joints": np.zeros(8), "action/gripper": [0.0],
                       "obs/images/left": np.zeros((64, 64, 3), np.uint8),
                       "obs/images/right": np.zeros((64, 64, 3), np.uint8)}, time=0.0)
        writer.finish()
    files = [e["file"] for e in Dataset(synthetic_dataset.root).episodes]
    assert files[-2:] == ["episodes/episode_000004.h5", "episodes/episode_000003.h5"]
