"""Min-max normalization: fitted on the training split, floored range, stored in the manifest."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dpl_data.dataset import Dataset
from dpl_data.errors import DatasetError
from dpl_data.normalization import MinMax, fit_minmax, load_normalization, store_normalization
from dpl_data.synthetic import make_synthetic_dataset


def test_apply_maps_low_and_high_to_the_ends_of_the_range() -> None:
    minmax = MinMax(np.array([0.0, -2.0]), np.array([4.0, 2.0]))
    y = minmax.apply(np.array([[0.0, -2.0], [4.0, 2.0], [1.0, 0.0]]))
    assert y.dtype == np.float32
    assert np.array_equal(y, np.array([[0.0, 0.0], [1.0, 1.0], [0.25, 0.5]], np.float32))


def test_a_given_output_range_is_used() -> None:
    minmax = MinMax(np.array([1.0]), np.array([3.0]), out_range=(-1.0, 1.0))
    assert np.allclose(minmax.apply(np.array([[1.0], [2.0], [3.0]]))[:, 0], [-1.0, 0.0, 1.0])


def test_a_joint_that_barely_moves_maps_near_the_middle_instead_of_blowing_up() -> None:
    minmax = MinMax(np.array([0.5]), np.array([0.5 + 1e-6]), min_range=0.01)
    y = minmax.apply(np.array([[0.5], [0.5 + 1e-6], [0.505]]))
    assert np.all(np.abs(y[:2, 0] - 0.5) < 1e-3)  # a 1 um wobble is not stretched over [0, 1]
    assert y[2, 0] == pytest.approx(1.0, abs=1e-3)  # the floor: 0.01 of range = the whole output range
    assert minmax.scale[0] == pytest.approx(100.0)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(2, 20), st.integers(1, 5)),
              elements=st.floats(-10, 10, allow_nan=False)),
       st.sampled_from([(0.0, 1.0), (-1.0, 1.0), (0.1, 0.9)]))
def test_invert_undoes_apply_and_training_data_stays_in_range(x: np.ndarray, out_range) -> None:
    minmax = MinMax(x.min(axis=0), x.max(axis=0), out_range)
    y = minmax.apply(x)
    assert np.all(y >= out_range[0] - 1e-5) and np.all(y <= out_range[1] + 1e-5)
    back = minmax.invert(y)
    assert np.allclose(back, x, atol=1e-5 * (1 + np.abs(x)) + 1e-3 * minmax.min_range)


def test_to_dict_round_trips_through_json_and_records_the_inverse() -> None:
    minmax = MinMax(np.array([0.0, 1.0]), np.array([2.0, 5.0]), (-1.0, 1.0), 0.05)
    d = json.loads(json.dumps(minmax.to_dict()))
    assert MinMax.from_dict(d) == minmax
    x = np.array([1.5, 2.0])
    assert np.allclose((x * np.array(d["scale"]) + np.array(d["offset"])), minmax.apply(x))


def test_bad_ranges_are_refused() -> None:
    with pytest.raises(DatasetError):
        MinMax(np.array([1.0]), np.array([0.0]))
    with pytest.raises(DatasetError):
        MinMax(np.array([0.0]), np.array([1.0]), out_range=(1.0, 1.0))
    with pytest.raises(DatasetError, match="expected"):
        MinMax(np.array([0.0, 0.0]), np.array([1.0, 1.0])).apply(np.zeros((4, 3)))


def test_fit_uses_only_the_training_split(tmp_path) -> None:
    dataset = make_synthetic_dataset(tmp_path / "ds", episodes=6, frames=20, cameras={})
    dataset.assign_splits(valid=0.5, seed=0)  # one of the two episodes at each position is valid
    dataset = Dataset(dataset.root)
    train = [e for e in dataset.episodes if e["split"] == "train"]
    assert len(train) == 3
    fitted = fit_minmax(dataset, ["obs/joints", "obs/ee_pos"])
    joints = np.concatenate([dataset.open_episode(e)["obs/joints"] for e in train])
    assert np.array_equal(fitted["obs/joints"].low, joints.min(axis=0).astype(np.float64))
    assert np.array_equal(fitted["obs/joints"].high, joints.max(axis=0).astype(np.float64))
    everything = fit_minmax(dataset, ["obs/joints"], split=None)["obs/joints"]
    assert not np.array_equal(everything.low, fitted["obs/joints"].low)


def test_store_and_load_keep_the_ranges_in_the_manifest(synthetic_dataset: Dataset) -> None:
    fitted = fit_minmax(synthetic_dataset, ["obs/joints"])
    store_normalization(synthetic_dataset, fitted)
    store_normalization(synthetic_dataset, fit_minmax(synthetic_dataset, ["obs/gripper"]))
    reopened = Dataset(synthetic_dataset.root)
    loaded = load_normalization(reopened)
    assert set(loaded) == {"obs/joints", "obs/gripper"}
    assert loaded["obs/joints"] == fitted["obs/joints"]
    assert reopened.manifest["normalization"]["split"] == "train"
    assert Dataset.rebuild(reopened.root).manifest["normalization"] == reopened.manifest["normalization"]


def test_fit_refuses_unknown_streams_images_and_empty_splits(synthetic_dataset: Dataset) -> None:
    with pytest.raises(DatasetError, match="no stream 'obs/nope'"):
        fit_minmax(synthetic_dataset, ["obs/nope"])
    with pytest.raises(DatasetError, match="cannot be min-max"):
        fit_minmax(synthetic_dataset, ["obs/images/left"])
    with pytest.raises(DatasetError, match="no episodes in split 'test'"):
        fit_minmax(synthetic_dataset, ["obs/joints"], split="test")
