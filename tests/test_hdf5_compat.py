"""Every kind of HDF5 file dpl writes opens in the HDF5 1.10 tools users have (Debian's h5dump).

`make test` installs hdf5-tools; without h5dump these tests fail rather than skip, so a
machine that cannot check compatibility does not report it as checked.
To cover a new kind of file, add one line to FILE_KINDS: a name and a function
(dataset, tmp_path) -> path of the file that kind writes.
"""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from dpl_data.convert import convert
from dpl_data.dataset import Dataset


def _episode(dataset: Dataset, tmp_path: Path) -> Path:
    return dataset.episode_path(dataset.episodes[0])


def _from_mcap(dataset: Dataset, tmp_path: Path) -> Path:
    convert(dataset.root, "mcap", tmp_path / "mcap")
    return convert(tmp_path / "mcap", "hdf5", tmp_path / "from_mcap").files[0]


def _robomimic(dataset: Dataset, tmp_path: Path) -> Path:
    return convert(dataset.root, "robomimic", tmp_path / "robomimic.hdf5").files[0]


def _repaired(dataset: Dataset, tmp_path: Path) -> Path:
    from dpl_data.repair import repair_dataset

    writer = dataset.new_episode({"seed": 9})
    with dataset.open_episode(0) as source:
        writer.copy_from({name: info.dataset for name, info in source.streams.items()}, source.length)
    writer.close()  # as a killed recorder leaves it: a flushed .partial
    (_, file, _), = repair_dataset(dataset.root).salvaged
    return dataset.root / file


def _segment_windows(dataset: Dataset, tmp_path: Path) -> Path:
    from dpl_data.segment import segment_to_file

    return segment_to_file(dataset, tmp_path / "windows.h5", ["obs/joints"], ["obs/joints"], nx=5).out


FILE_KINDS: dict[str, Callable[[Dataset, Path], Path]] = {
    "episode": _episode,
    "converted from MCAP": _from_mcap,
    "robomimic export": _robomimic,
    "salvaged by repair": _repaired,
    "segment windows": _segment_windows,
}


@pytest.mark.parametrize("kind", FILE_KINDS)
def test_h5dump_1_10_reads_the_header_of_every_file_kind(kind, synthetic_dataset, tmp_path):
    h5dump = shutil.which("h5dump")
    assert h5dump is not None, "h5dump not on PATH: install hdf5-tools (make test does)"
    path = FILE_KINDS[kind](synthetic_dataset, tmp_path)
    result = subprocess.run([h5dump, "-H", str(path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "error" not in result.stderr.lower(), result.stderr
    assert 'ATTRIBUTE "success"' in result.stdout or kind in ("robomimic export", "segment windows")
    assert "DATASET" in result.stdout


def test_the_h5dump_on_path_is_older_than_the_hdf5_inside_h5py():
    """The check is only worth something against an older library than the one that wrote the files."""
    import re

    import h5py

    result = subprocess.run(["h5dump", "--version"], capture_output=True, text=True, timeout=30)
    found = re.search(r"Version (\d+)\.(\d+)", result.stdout)
    assert found is not None, result.stdout
    tool = (int(found.group(1)), int(found.group(2)))
    assert tool < tuple(h5py.version.hdf5_version_tuple[:2]), (tool, h5py.version.hdf5_version)
