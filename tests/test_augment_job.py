"""`dpl augment` end to end: the dataset it writes, its records, and workers that change no bit."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from augment.job import augment_dataset
from augment.options import AugmentOptions, parse_speeds
from augment.variant import Variant
from dpl_data.cli import main
from dpl_data.dataset import Dataset
from dpl_data.episode_reader import read_episode
from dpl_data.synthetic import make_synthetic_dataset
from tests.conftest import tree_hashes


@pytest.fixture
def small_dataset(tmp_path: Path) -> Dataset:
    """Four 24-frame stereo episodes at A, C, E, A; the last one in the validation split."""
    dataset = make_synthetic_dataset(tmp_path / "data" / "towel", episodes=4, frames=24,
                                     cameras={"left": (16, 16), "right": (16, 16)})
    manifest = json.loads((dataset.root / "dataset.json").read_text())
    manifest["episodes"][3]["split"] = "valid"
    (dataset.root / "dataset.json").write_text(json.dumps(manifest))
    return Dataset(dataset.root)


def test_paper_002_speeds_give_five_episodes_per_original_with_the_originals_untouched(
        small_dataset: Dataset, tmp_path: Path) -> None:
    options = AugmentOptions(speeds=parse_speeds("0.5,0.75,1.0,1.25,1.5"))
    report = augment_dataset(small_dataset, tmp_path / "aug", options)
    out = Dataset(report.out)
    assert report.originals == 4 and report.derived == 16  # speed 1.0 is the original itself
    entries = out.episodes
    assert [e["speed"] for e in entries[:5]] == [1.0, 0.5, 0.75, 1.25, 1.5]
    assert [e["length"] for e in entries[:5]] == [24, 48, 32, 19, 16]  # round(24 / s)
    assert [e["split"] for e in entries[15:]] == ["valid"] * 5  # variants keep their parent's split
    with small_dataset.open_episode(0) as parent, out.open_episode(0) as copy:
        for name in parent.streams:
            assert np.array_equal(parent[name], copy[name]), name
        assert copy.attrs["source"] == "synthetic" and copy.attrs["created"] == parent.attrs["created"]
    with out.open_episode(1) as slow:
        derivation = json.loads(slow.attrs["derivation"])
        assert slow.attrs["source"] == "augment:speed=0.5" and slow.attrs["speed"] == 0.5
        assert derivation["kind"] == "speed" and derivation["parent"]["file"] == "episodes/episode_000000.h5"
        assert np.allclose(np.diff(slow["time"]), 0.1)


def test_workers_1_and_2_write_identical_files(small_dataset: Dataset, tmp_path: Path) -> None:
    options = dict(speeds=(0.5, 1.5), time_warps=2, filter_sigma_s=0.2, seed=7)
    one = augment_dataset(small_dataset, tmp_path / "one", AugmentOptions(workers=1, **options))
    two = augment_dataset(small_dataset, tmp_path / "two", AugmentOptions(workers=2, **options))
    hashes_one = {Path(k).relative_to(one.out): v for k, v in tree_hashes(one.out).items() if ".lock" not in k}
    hashes_two = {Path(k).relative_to(two.out): v for k, v in tree_hashes(two.out).items() if ".lock" not in k}
    assert len(hashes_one) == 4 * 5 + 1 and hashes_one == hashes_two


def test_a_derived_episode_is_regenerated_from_its_parent_and_derivation(small_dataset: Dataset,
                                                                          tmp_path: Path) -> None:
    report = augment_dataset(small_dataset, tmp_path / "aug",
                             AugmentOptions(time_warps=1, filter_sigma_s=0.3, include_original=False, seed=3))
    out = Dataset(report.out)
    with out.open_episode(2) as derived:
        record = json.loads(derived.attrs["derivation"])
        assert record["warp"]["seed"] == [3, 2, 0] and record["filter"] == {
            "sigma": 0.3, "unit": "s", "sigma_frames": 3.0, "streams": "continuous"}
        with read_episode(small_dataset.root / record["parent"]["file"]) as parent:
            again, _ = Variant.from_derivation(record).derive({n: parent[n] for n in parent.streams}, 10.0)
        for name in derived.streams:
            assert np.array_equal(again[name], derived[name]), name


def test_without_a_dataset_it_takes_the_one_written_last_and_says_so(small_dataset: Dataset, tmp_path: Path,
                                                                     capsys, monkeypatch) -> None:
    older = make_synthetic_dataset(tmp_path / "data" / "older", episodes=1, frames=10, cameras={})
    os.utime(older.root / "dataset.json", (1, 1))
    monkeypatch.setenv("DPL_DATA", str(tmp_path / "data"))
    assert main(["augment", "--speeds", "2", "--no-original"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first == f"dataset: {small_dataset.root} (the one written last under the data root)"
    out = Dataset(tmp_path / "data" / "towel-aug")
    assert [e["length"] for e in out.episodes] == [12, 12, 12, 12]


def test_a_killed_augment_loses_no_finished_episode_and_repair_enters_them(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    from dpl_data.repair import repair_dataset

    source = make_synthetic_dataset(tmp_path / "src", episodes=40, frames=20, cameras={"left": (32, 32)})
    out = tmp_path / "aug"
    process = subprocess.Popen([sys.executable, "-m", "dpl_data.cli", "augment", str(source.root), "--speeds",
                                "0.25,0.5,2", "--out", str(out)], stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list((out / "episodes").glob("episode_*.h5"))) < 12:
        time.sleep(0.01)
    process.send_signal(signal.SIGKILL)
    process.wait()
    finished = sorted((out / "episodes").glob("episode_*.h5"))
    assert 12 <= len(finished) < 160, "the job was not killed mid-way"
    for path in finished:
        with read_episode(path) as episode:  # every finished file is complete
            assert episode.length in (20, 80, 40, 10)
    in_manifest = {e["file"] for e in Dataset(out).episodes}
    assert in_manifest <= {f"episodes/{p.name}" for p in finished}
    report = repair_dataset(out)
    assert report.episodes == len(list((out / "episodes").glob("episode_*.h5"))) >= len(finished)
