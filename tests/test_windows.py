"""Sliding windows (paper 002, eq. (2)): counts, contents, alignment, the segment file."""

from __future__ import annotations

import numpy as np
import pytest

from dpl_data.dataset import Dataset
from dpl_data.normalization import fit_minmax
from dpl_data.windows import WindowError, make_windows, read_windows, segment_dataset, window_starts, write_windows


def test_an_episode_of_t_frames_gives_t_minus_nx_plus_1_windows_at_stride_1() -> None:
    assert list(window_starts(12, 10, 10)) == [0, 1, 2]
    assert len(window_starts(130, 10, 5)) == 121
    assert list(window_starts(10, 3, 3, stride=4)) == [0, 4]  # 8 would need frames 8..10
    assert list(window_starts(5, 2, 2, offset=3)) == [0]  # targets 3..4
    assert len(window_starts(4, 5, 5)) == 0


def test_window_contents_match_a_hand_computation() -> None:
    x = np.arange(12, dtype=np.float32).reshape(6, 2)  # frame t holds (2t, 2t+1)
    y = 100 + np.arange(6, dtype=np.float32).reshape(6, 1)
    windows = make_windows([x], [y], nx=4, ny=2)
    assert windows.inputs.shape == (3, 4, 2) and windows.targets.shape == (3, 2, 1)
    assert windows.inputs[1].tolist() == [[2, 3], [4, 5], [6, 7], [8, 9]]  # frames 1..4
    assert windows.targets[1].tolist() == [[101], [102]]  # frames 1..2: aligned with the input's start
    assert windows.start.tolist() == [0, 1, 2] and windows.episode.tolist() == [0, 0, 0]
    shifted = make_windows([x], [y], nx=2, ny=2, offset=2)
    assert shifted.targets[0].tolist() == [[102], [103]] and len(shifted) == 3


def test_windows_from_several_episodes_are_stacked_with_their_episode_index() -> None:
    a = np.zeros((5, 1), np.float32)
    b = np.ones((7, 1), np.float32)
    windows = make_windows([a, b], [a, b], nx=3, ny=3, stride=2, episode_ids=[4, 9])
    assert windows.episode.tolist() == [4, 4, 9, 9, 9]
    assert windows.start.tolist() == [0, 2, 0, 2, 4]
    assert np.all(windows.inputs[windows.episode == 9] == 1)


def test_a_window_longer_than_an_episode_is_refused() -> None:
    with pytest.raises(WindowError, match="shorter than the window"):
        make_windows([np.zeros((5, 1))], [np.zeros((5, 1))], nx=6, ny=1)
    with pytest.raises(WindowError):
        window_starts(10, 0, 1)


def test_segment_dataset_concatenates_streams_and_indexes_the_manifest(synthetic_dataset: Dataset) -> None:
    windows = segment_dataset(synthetic_dataset, ["obs/ee_pos", "obs/gripper"], ["obs/joints"], nx=10, ny=10)
    assert len(windows) == 3 * (30 - 10 + 1)
    assert windows.inputs.shape[1:] == (10, 4) and windows.targets.shape[1:] == (10, 8)
    k = int(np.flatnonzero((windows.episode == 2) & (windows.start == 7))[0])
    with synthetic_dataset.open_episode(2) as episode:
        assert np.array_equal(windows.inputs[k, :, :3], episode["obs/ee_pos"][7:17])
        assert np.array_equal(windows.inputs[k, :, 3:], episode["obs/gripper"][7:17])
        assert np.array_equal(windows.targets[k], episode["obs/joints"][7:17])


def test_segment_dataset_normalizes_the_streams_it_has_ranges_for(synthetic_dataset: Dataset) -> None:
    ranges = fit_minmax(synthetic_dataset, ["obs/joints"])
    windows = segment_dataset(synthetic_dataset, ["obs/ee_pos"], ["obs/joints"], nx=5, ny=5, normalization=ranges)
    assert windows.targets.min() == pytest.approx(0.0) and windows.targets.max() == pytest.approx(1.0)
    with synthetic_dataset.open_episode(0) as episode:
        assert np.array_equal(windows.inputs[0], episode["obs/ee_pos"][:5])  # no range: raw


def test_the_windows_file_round_trips_and_is_never_overwritten(synthetic_dataset: Dataset, tmp_path) -> None:
    ranges = fit_minmax(synthetic_dataset, ["obs/joints"])
    windows = segment_dataset(synthetic_dataset, ["obs/ee_pos"], ["obs/joints"], nx=4, ny=4, normalization=ranges)
    (tmp_path / "out").mkdir()
    path = write_windows(windows, tmp_path / "out" / "w.h5", meta={"nx": 4}, normalization=ranges)
    back, meta, back_ranges = read_windows(path)
    assert np.array_equal(back.inputs, windows.inputs) and np.array_equal(back.start, windows.start)
    assert meta == {"nx": 4} and back_ranges == ranges
    with pytest.raises(WindowError, match="exists already"):
        write_windows(windows, path)
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["w.h5"]  # no temporary left behind


def test_dpl_segment_writes_counted_normalized_windows_and_stores_the_ranges(synthetic_dataset: Dataset,
                                                                             tmp_path, capsys) -> None:
    from dpl_data.cli import main
    from dpl_data.normalization import load_normalization

    out = tmp_path / "w.h5"
    code = main(["segment", str(synthetic_dataset.root), "--window", "10", "--target-window", "5", "--stride", "3",
                 "--inputs", "obs/ee_pos,obs/gripper", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    windows, meta, ranges = read_windows(out)
    assert len(windows) == 3 * 7  # starts 0, 3, ..., 18 in each 30-frame episode (18 + 10 <= 30 < 21 + 10)
    assert windows.start.tolist()[:7] == [0, 3, 6, 9, 12, 15, 18]
    assert meta["input_names"] == ["x", "y", "z", "gripper"] and meta["nx"] == 10 and meta["ny"] == 5
    assert [e["split"] for e in meta["episodes"]] == ["train"] * 3
    stored = load_normalization(Dataset(synthetic_dataset.root))
    assert set(stored) == set(ranges) == {"obs/ee_pos", "obs/gripper", "obs/joints"}
    with synthetic_dataset.open_episode(1) as episode:
        k = int(np.flatnonzero((windows.episode == 1) & (windows.start == 9))[0])
        assert np.allclose(ranges["obs/joints"].invert(windows.targets[k]), episode["obs/joints"][9:14], atol=1e-6)
    assert "21 windows from 3 episodes" in capsys.readouterr().out
