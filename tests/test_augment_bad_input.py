"""Bad input to augment, calibrate-stereo and segment: one line, exit code 2, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from dpl_data.dataset import Dataset
from dpl_data.synthetic import make_synthetic_dataset
from tests.test_bad_input import assert_refused


@pytest.fixture
def stereo(tmp_path: Path) -> Dataset:
    return make_synthetic_dataset(tmp_path / "stereo", episodes=2, frames=12,
                                  cameras={"left": (16, 16), "right": (16, 16)})


@pytest.mark.parametrize(("speeds", "match"), [
    ("0", "must be a finite number > 0"),
    ("-1", "must be a finite number > 0"),
    ("0.5,-0.5", "must be a finite number > 0"),
    ("abc", "'abc' is not a number"),
    ("", "empty list"),
    (",", "empty list"),
    ("0.5,,1.5", "empty entry"),
    ("nan", "finite"),
    ("1.5,1.5", "given twice"),
])
def test_bad_speeds_are_refused_and_nothing_is_written(stereo: Dataset, tmp_path: Path, capsys, speeds: str,
                                                       match: str) -> None:
    out = tmp_path / "out"
    assert_refused(capsys, ["augment", stereo.root, "--speeds", speeds, "--out", out], [stereo.root], out,
                   match=match)


@pytest.mark.parametrize(("args", "match"), [
    (["--time-warp", "2", "--min-speed", "1.5", "--max-speed", "0.5"], "is above --max-speed"),
    (["--time-warp", "2", "--min-speed", "0"], "--min-speed must be"),
    (["--speeds", "2", "--filter-sigma", "0"], "--filter-sigma must be"),
    (["--speeds", "2", "--workers", "0"], "--workers must be >= 1"),
    (["--time-warp", "-1"], "--time-warp must be >= 0"),
    ([], "nothing to do"),
])
def test_bad_augment_options_are_refused(stereo: Dataset, tmp_path: Path, capsys, args, match: str) -> None:
    out = tmp_path / "out"
    assert_refused(capsys, ["augment", stereo.root, *args, "--out", out], [stereo.root], out, match=match)


def test_an_output_that_exists_is_refused_and_left_alone(stereo: Dataset, tmp_path: Path, capsys) -> None:
    out = tmp_path / "taken"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert_refused(capsys, ["augment", stereo.root, "--speeds", "2", "--out", out], [stereo.root, out],
                   match="exists already")
    windows = tmp_path / "w.h5"
    windows.write_bytes(b"not mine to overwrite")
    assert_refused(capsys, ["segment", stereo.root, "--window", "4", "--out", windows], [stereo.root, windows],
                   match="exists already")


def test_a_dataset_with_no_episodes_is_refused_by_all_three(tmp_path: Path, capsys) -> None:
    empty = Dataset.create(tmp_path / "empty", "towel", 10.0).root
    out = tmp_path / "out"
    assert_refused(capsys, ["augment", empty, "--speeds", "2", "--out", out], [empty], out, match="no episodes")
    assert_refused(capsys, ["calibrate-stereo", empty], [empty], match="no episodes")
    assert_refused(capsys, ["segment", empty, "--window", "3", "--out", out], [empty], out, match="no episodes")


def test_a_mono_dataset_is_refused_by_calibrate_stereo(tmp_path: Path, capsys) -> None:
    mono = make_synthetic_dataset(tmp_path / "mono", episodes=1, frames=5, cameras={"head": (8, 8)}).root
    assert_refused(capsys, ["calibrate-stereo", mono], [mono], match="the dataset has head")


@pytest.mark.parametrize(("args", "match"), [
    (["--window", "13"], "12 frames, shorter than the window (13 frames"),
    (["--window", "4", "--target-window", "20"], "shorter than the window (20 frames"),
    (["--window", "4", "--inputs", "obs/elbow"], "no numeric stream 'obs/elbow'"),
    (["--window", "4", "--targets", "obs/images/left"], "no numeric stream 'obs/images/left'"),
    (["--window", "0"], "nx, ny, stride >= 1"),
    (["--window", "4", "--range", "abc"], "--range: 'abc'"),
    (["--window", "4", "--range", "1,0"], "output range"),
])
def test_bad_segment_requests_are_refused_and_nothing_is_written(stereo: Dataset, tmp_path: Path, capsys, args,
                                                                 match: str) -> None:
    out = tmp_path / "w.h5"
    assert_refused(capsys, ["segment", stereo.root, *args, "--out", out], [stereo.root], out, match=match)
