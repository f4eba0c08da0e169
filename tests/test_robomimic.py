"""Robomimic export: the layout robomimic's SequenceDataset and file_utils read, with our numbers in it."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from dpl_data.dataset import Dataset
from dpl_data.errors import ConversionError
from dpl_data.robomimic_export import default_action_streams, export_robomimic, obs_key


def make_dataset(root: Path, lengths: tuple[int, ...] = (5, 7, 4), *, human: bool = False) -> Dataset:
    rng = np.random.default_rng(1)
    dataset = Dataset.create(root, "handover", 50.0)
    for length in lengths:
        writer = dataset.new_episode({"scene": json.dumps({"table_height": 0.7})},
                                     camera_info={"front": {"fovy": 60.0}})
        for k in range(length):
            frame = {
                "obs/joints": rng.standard_normal(4), "obs/gripper": [0.0], "obs/ee_pos": rng.random(3),
                "action/joints": rng.standard_normal(4), "action/ee_pos": rng.random(3), "action/gripper": [k % 2],
                "obs/images/front": rng.integers(0, 256, (6, 8, 3), dtype=np.uint8),
            }
            if human:
                frame["obs/human/palm"] = rng.random(3)
                frame["obs/human/elbow"] = rng.random(3)
            writer.append(frame, time=k / 50.0)
        writer.finish()
    return dataset


def items(dataset: Dataset) -> list[tuple[Path, str]]:
    return [(dataset.episode_path(e), e["split"]) for e in dataset.episodes]


def test_layout_num_samples_total_and_env_args(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds", human=True)
    result = export_robomimic(items(dataset), tmp_path / "rm.hdf5")
    assert result.demos == 3 and result.total == 16
    assert result.action_streams == ("action/joints", "action/gripper")
    assert result.skipped_streams == ("action/ee_pos",)
    with h5py.File(tmp_path / "rm.hdf5", "r") as f:
        assert sorted(f["data"]) == ["demo_0", "demo_1", "demo_2"]
        demo = f["data/demo_1"]
        assert demo.attrs["num_samples"] == 7
        assert sorted(demo["obs"]) == ["ee_pos", "front_image", "gripper", "human_elbow", "human_palm", "joints"]
        assert demo["obs/front_image"].shape == (7, 6, 8, 3) and demo["obs/front_image"].dtype == np.uint8
        assert demo["actions"].shape == (7, 5)
        assert f["data"].attrs["total"] == 16
        env = json.loads(f["data"].attrs["env_args"])
        assert env["env_name"] == "handover" and env["type"] == 2
        assert env["env_kwargs"]["rate_hz"] == 50.0 and env["env_kwargs"]["scene"] == {"table_height": 0.7}
        assert env["env_kwargs"]["cameras"]["front"]["fovy"] == 60.0
        assert json.loads(f["data"].attrs["dpl_action_streams"]) == ["action/joints", "action/gripper"]
        assert json.loads(f["data"].attrs["dpl_action_names"])[-1] == "gripper"


def test_values_actions_rewards_dones_and_next_obs(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds")
    export_robomimic(items(dataset), tmp_path / "rm.hdf5")
    with dataset.open_episode(2) as episode, h5py.File(tmp_path / "rm.hdf5", "r") as f:
        demo = f["data/demo_2"]
        assert np.array_equal(demo["obs/joints"][()], episode["obs/joints"])
        assert np.array_equal(demo["obs/front_image"][()], episode["obs/images/front"])
        expected = np.concatenate([episode["action/joints"], episode["action/gripper"]], axis=1)
        assert np.array_equal(demo["actions"][()], expected)
        assert np.array_equal(demo["rewards"][()], np.zeros(4))
        assert demo["dones"][()].tolist() == [0, 0, 0, 1]
        assert np.array_equal(demo["next_obs/joints"][()], np.concatenate([episode["obs/joints"][1:],
                                                                           episode["obs/joints"][-1:]]))
        images = episode["obs/images/front"]
        assert np.array_equal(demo["next_obs/front_image"][()], np.concatenate([images[1:], images[-1:]]))


def test_masks_follow_the_manifest_splits(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds", lengths=(3, 3, 3, 3))
    entries = dataset.episodes
    splits = ["train", "valid", "train", "valid"]
    pairs = [(dataset.episode_path(e), s) for e, s in zip(entries, splits, strict=True)]
    export_robomimic(pairs, tmp_path / "rm.hdf5")
    with h5py.File(tmp_path / "rm.hdf5", "r") as f:
        # robomimic reads them as `elem.decode("utf-8")` for elem in f["mask/<key>"][:]
        assert [e.decode("utf-8") for e in f["mask/train"][:]] == ["demo_0", "demo_2"]
        assert [e.decode("utf-8") for e in f["mask/valid"][:]] == ["demo_1", "demo_3"]


def test_no_valid_episodes_gives_an_empty_valid_mask(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds", lengths=(3,))
    export_robomimic(items(dataset), tmp_path / "rm.hdf5", next_obs=False)
    with h5py.File(tmp_path / "rm.hdf5", "r") as f:
        assert f["mask/valid"].shape == (0,) and "next_obs" not in f["data/demo_0"]


def test_chosen_action_streams_are_concatenated_in_the_given_order(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds", lengths=(3,))
    result = export_robomimic(items(dataset), tmp_path / "rm.hdf5", action_streams=["action/ee_pos", "action/gripper"])
    with dataset.open_episode(0) as episode, h5py.File(tmp_path / "rm.hdf5", "r") as f:
        expected = np.concatenate([episode["action/ee_pos"], episode["action/gripper"]], axis=1)
        assert np.array_equal(f["data/demo_0/actions"][()], expected)
    assert result.skipped_streams == ("action/joints",)


def test_missing_action_stream_is_refused_and_nothing_written(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds", lengths=(3,))
    out = tmp_path / "rm.hdf5"
    with pytest.raises(ConversionError, match="action streams recorded: action/ee_pos, action/gripper, action/joints"):
        export_robomimic(items(dataset), out, action_streams=["action/torque"])
    assert list(tmp_path.iterdir()) == [tmp_path / "ds"]


def test_episodes_with_different_streams_are_refused(tmp_path: Path) -> None:
    a = make_dataset(tmp_path / "a", lengths=(3,))
    b = make_dataset(tmp_path / "b", lengths=(3,), human=True)
    with pytest.raises(ConversionError, match="streams differ"):
        export_robomimic(items(a) + items(b), tmp_path / "rm.hdf5")
    assert not (tmp_path / "rm.hdf5").exists()


def test_existing_file_is_refused(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path / "ds", lengths=(3,))
    (tmp_path / "rm.hdf5").write_bytes(b"mine")
    with pytest.raises(ConversionError, match="exists already"):
        export_robomimic(items(dataset), tmp_path / "rm.hdf5")
    assert (tmp_path / "rm.hdf5").read_bytes() == b"mine"


def test_key_names_and_default_actions() -> None:
    assert obs_key("obs/images/left") == "left_image" and obs_key("obs/human/palm") == "human_palm"
    assert default_action_streams(["action/ee_pos", "action/gripper"]) == ["action/ee_pos", "action/gripper"]
    assert default_action_streams(["action/joints", "action/ee_pos"]) == ["action/joints"]


def test_robomimic_sequence_dataset_reads_the_file(tmp_path: Path) -> None:
    """Runs only where robomimic is installed (it is not a dependency of dpl)."""
    robomimic_dataset = pytest.importorskip("robomimic.utils.dataset")
    obs_utils = pytest.importorskip("robomimic.utils.obs_utils")
    dataset = make_dataset(tmp_path / "ds")
    pairs = [(p, "valid" if i == 1 else "train") for i, (p, _) in enumerate(items(dataset))]
    export_robomimic(pairs, tmp_path / "rm.hdf5")
    obs_utils.initialize_obs_utils_with_obs_specs(
        {"obs": {"low_dim": ["joints", "gripper", "ee_pos"], "rgb": ["front_image"]}})
    loaded = robomimic_dataset.SequenceDataset(
        hdf5_path=str(tmp_path / "rm.hdf5"), obs_keys=("joints", "gripper", "ee_pos", "front_image"),
        dataset_keys=("actions", "rewards", "dones"), seq_length=3, hdf5_cache_mode="low_dim",
        filter_by_attribute="valid")
    assert len(loaded) == 7  # demo_1 has 7 samples
    item = loaded[0]
    assert item["actions"].shape == (3, 5) and item["obs"]["front_image"].shape == (3, 6, 8, 3)
