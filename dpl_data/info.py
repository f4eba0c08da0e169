"""`dpl info`: what a dataset or one episode holds, as a plain dict (the CLI renders it)."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path
from typing import Any

from dpl_data.dataset import MANIFEST, open_dataset
from dpl_data.episode_reader import read_episode
from dpl_data.errors import DplError
from dpl_data.input_paths import DIRECTORY, MISSING, path_kind


def _dir_size(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def describe(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Summary of a dataset directory or an episode file."""
    path = Path(path)
    kind = path_kind(path)
    if kind == MISSING:
        raise DplError(f"{path}: no such file or directory")
    if kind == DIRECTORY:
        return describe_dataset(path)
    return describe_episode(path)


def describe_episode(path: Path) -> dict[str, Any]:
    with read_episode(path) as episode:
        numeric = episode.numeric()  # loading checks every numeric stream (NaN, Inf)
        time = numeric["time"]
        return {
            "kind": "episode",
            "path": str(path),
            "task": episode.attrs["task"],
            "frames": episode.length,
            "duration_s": float(time[-1] - time[0]) if episode.length else 0.0,
            "rate_hz": episode.attrs["rate_hz"],
            "attrs": episode.attrs,
            "streams": {n: {"shape": list(i.shape), "dtype": str(i.dtype), "unit": i.unit}
                        for n, i in sorted(episode.streams.items())},
            "size_bytes": episode.size_bytes(),
        }


def describe_dataset(root: Path) -> dict[str, Any]:
    if path_kind(root / MANIFEST) == MISSING:
        raise DplError(f"{root}: not a dataset (no {MANIFEST}) and not an episode file")
    dataset = open_dataset(root)
    entries = dataset.episodes
    return {
        "kind": "dataset",
        "path": str(root),
        "task": dataset.task,
        "rate_hz": dataset.rate_hz,
        "episodes": len(entries),
        "frames": sum(int(e.get("length", 0)) for e in entries),
        "positions": dict(sorted(Counter(str(e.get("position", "")) or "free" for e in entries).items())),
        "success": sum(bool(e.get("success")) for e in entries),
        "splits": dict(sorted(Counter(str(e.get("split", "train")) for e in entries).items())),
        "speeds": sorted({float(e.get("speed", 1.0)) for e in entries}),
        "streams": dataset.manifest.get("streams", {}),
        "partials": [str(p.relative_to(root)) for p in dataset.partials()],
        "size_bytes": _dir_size(root),
        "extra": {k: v for k, v in dataset.manifest.items()
                  if k not in ("dpl_dataset", "task", "rate_hz", "streams", "episodes")},
    }
