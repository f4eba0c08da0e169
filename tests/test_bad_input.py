"""The bad-input corpus: each gives one line on stderr, exit code 2, and leaves every file as it was."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from dpl_data.cli import main
from dpl_data.dataset import Dataset
from tests.conftest import tree_hashes


def raw_episode(path: Path, streams: dict[str, np.ndarray]) -> Path:
    """An episode written with bare h5py, so it can break the contract on purpose."""
    with h5py.File(path, "w") as f:
        f.attrs.update({"dpl_format": 1, "task": "towel", "rate_hz": 10.0, "created": "2026-01-01T00:00:00"})
        for name, values in streams.items():
            f.create_dataset(name, data=values)
    return path


def good_streams(frames: int = 5) -> dict[str, np.ndarray]:
    return {"time": np.arange(frames) * 0.1, "obs/joints": np.zeros((frames, 3), np.float32)}


def run_cli(capsys, args: list[str]) -> tuple[int, str]:
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


def assert_refused(capsys, args, watched: list[Path], must_not_exist: Path | None = None, match: str = ""):
    before = {str(p): tree_hashes(p) for p in watched if p.exists()}
    code, err = run_cli(capsys, args)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dpl: error: "), err
    assert err == lines[0] + "\n", repr(err)  # nothing before or after the line, not even a blank one
    assert "Traceback" not in err
    assert match.lower() in lines[0].lower(), lines[0]
    assert {str(p): tree_hashes(p) for p in watched if p.exists()} == before
    if must_not_exist is not None:
        assert not must_not_exist.exists()
    return lines[0]


def test_truncated_h5(tmp_path, capsys, synthetic_dataset):
    src = synthetic_dataset.root / "episodes" / "episode_000000.h5"
    bad = tmp_path / "truncated.h5"
    bad.write_bytes(src.read_bytes()[: src.stat().st_size // 3])
    assert_refused(capsys, ["info", bad], [bad], match="truncated.h5")
    assert_refused(capsys, ["view", bad, "--out", tmp_path / "x.png"], [bad], tmp_path / "x.png", match="truncated")


def test_wrong_dtype(tmp_path, capsys):
    streams = good_streams()
    streams["obs/joints"] = streams["obs/joints"].astype(np.float64)
    bad = raw_episode(tmp_path / "dtype.h5", streams)
    assert_refused(capsys, ["info", bad], [bad], match="dtype float64")


def test_mismatched_lengths(tmp_path, capsys):
    streams = good_streams()
    streams["obs/joints"] = streams["obs/joints"][:3]
    bad = raw_episode(tmp_path / "lengths.h5", streams)
    assert_refused(capsys, ["info", bad], [bad], match="3 frames, but time has 5")


def test_nan_in_a_stream(tmp_path, capsys):
    streams = good_streams()
    streams["obs/joints"][2, 1] = np.nan
    bad = raw_episode(tmp_path / "nan.h5", streams)
    assert_refused(capsys, ["info", bad], [bad], match="NaN")


def test_missing_streams(tmp_path, capsys):
    bad = raw_episode(tmp_path / "notime.h5", {"obs/joints": np.zeros((4, 3), np.float32)})
    assert_refused(capsys, ["info", bad], [bad], match="missing stream 'time'")


def test_missing_stream_in_one_episode_of_a_dataset(tmp_path, capsys, synthetic_dataset):
    path = synthetic_dataset.root / "episodes" / "episode_000003.h5"
    raw_episode(path, good_streams())
    (synthetic_dataset.root / "dataset.json").unlink()
    assert_refused(capsys, ["repair", synthetic_dataset.root], [synthetic_dataset.root],
                   match="streams differ")


def test_empty_dataset(tmp_path, capsys):
    empty = Dataset.create(tmp_path / "empty", "towel", 10.0).root
    out = tmp_path / "out"
    assert_refused(capsys, ["convert", empty, "--to", "mcap", "--out", out], [empty], out, match="no episodes")


def test_not_a_dataset(tmp_path, capsys):
    folder = tmp_path / "folder"
    folder.mkdir()
    assert_refused(capsys, ["info", folder], [folder], match="not a dataset")


def test_unknown_to(tmp_path, capsys, synthetic_dataset):
    out = tmp_path / "out"
    assert_refused(capsys, ["convert", synthetic_dataset.root, "--to", "parquet", "--out", out],
                   [synthetic_dataset.root], out, match="parquet")


def test_missing_path(tmp_path, capsys):
    missing = tmp_path / "nope"
    assert_refused(capsys, ["info", missing], [], match="nope")
    assert_refused(capsys, ["convert", missing, "--to", "mcap", "--out", tmp_path / "o"], [], tmp_path / "o",
                   match="nope")
    assert_refused(capsys, ["repair", missing], [], match="nope")


def test_truncated_mcap(tmp_path, capsys, synthetic_dataset):
    mcap_dir = tmp_path / "mcap"
    code, err = run_cli(capsys, ["convert", synthetic_dataset.root, "--to", "mcap", "--out", mcap_dir])
    assert code == 0, err
    good = sorted(mcap_dir.glob("*.mcap"))[0]
    bad = tmp_path / "truncated.mcap"
    bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    out = tmp_path / "back"
    assert_refused(capsys, ["convert", bad, "--to", "hdf5", "--out", out], [bad], out, match="truncated.mcap")


def test_corrupt_manifest(tmp_path, capsys, synthetic_dataset):
    (synthetic_dataset.root / "dataset.json").write_text("{ not json")
    assert_refused(capsys, ["info", synthetic_dataset.root], [synthetic_dataset.root], match="manifest")


def test_existing_destination_is_not_overwritten(tmp_path, capsys, synthetic_dataset):
    out = tmp_path / "taken"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert_refused(capsys, ["convert", synthetic_dataset.root, "--to", "mcap", "--out", out],
                   [synthetic_dataset.root, out], match="taken")


def test_the_installed_command_prints_one_line_and_exits_2(tmp_path):
    dpl = shutil.which("dpl", path=str(Path(sys.executable).parent))
    assert dpl is not None
    result = subprocess.run([dpl, "info", str(tmp_path / "missing.h5")], capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "missing.h5" in result.stderr
