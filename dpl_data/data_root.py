"""Where datasets and runs live by default: the data root, the dataset written last under it, the runs root.

Commands that take an optional DATASET (`dpl augment`, `dpl segment`,
`dpl calibrate-stereo`) use the one whose manifest changed last under the data
root (`./data`, or `$DPL_DATA`), and say which in their first line.
"""

from __future__ import annotations

import os
from pathlib import Path

from dpl_data.dataset import MANIFEST
from dpl_data.errors import DatasetError

DATA_ROOT_ENV = "DPL_DATA"
DEFAULT_DATA_ROOT = Path("data")


RUNS_ROOT_ENV = "DPL_RUNS"
DEFAULT_RUNS_ROOT = Path("runs")


def data_root() -> Path:
    return Path(os.environ.get(DATA_ROOT_ENV) or DEFAULT_DATA_ROOT)


def runs_root() -> Path:
    """Where `dpl train`, `dpl eval` and `dpl reproduce` put their run directories (`./runs` or `$DPL_RUNS`)."""
    return Path(os.environ.get(RUNS_ROOT_ENV) or DEFAULT_RUNS_ROOT)


def latest_dataset(root: Path | None = None) -> Path:
    """The dataset directory under `root` whose manifest was modified last (ties: the later name)."""
    root = data_root() if root is None else Path(root)
    manifests = [p for p in root.glob(f"*/{MANIFEST}") if p.is_file()] if root.is_dir() else []
    if not manifests:
        raise DatasetError(f"{root}: no dataset found under the data root; name one, or set {DATA_ROOT_ENV}")
    newest = max(manifests, key=lambda p: (p.stat().st_mtime_ns, p.parent.name))
    return newest.parent


def dataset_or_latest(dataset: Path | None) -> tuple[Path, bool]:
    """(the dataset to use, whether it was picked as the latest rather than named)."""
    if dataset is not None:
        return Path(dataset), False
    return latest_dataset(), True
