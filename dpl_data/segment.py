"""`dpl segment`: cut a dataset into paper 002's sliding windows and write them to one file.

The file (see windows.write_windows) holds `inputs` (N, NX, D_in), `targets`
(N, NY, D_out), `episode` (N,) and `start` (N,), and as JSON attributes the
normalization used and `meta`: the streams and their per-dimension names, NX,
NY, stride, target offset, and the manifest's episode list (file, split,
length, position, speed), which `episode` indexes; so a trainer can pick its
training windows by split.

Normalization (on by default): each stream's min-max range over the training
split. A range already in the manifest with the same output range is reused;
otherwise it is fitted and stored there, so training and evaluation later
scale the same way. Every check runs before anything is written.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from dpl_data.dataset import Dataset
from dpl_data.errors import DatasetError
from dpl_data.normalization import MinMax, fit_minmax, load_normalization, store_normalization
from dpl_data.windows import WindowError, check_streams, segment_dataset, write_windows

PAPER_002_INPUTS = ("obs/human/palm", "obs/human/elbow")
PAPER_002_TARGETS = ("obs/joints",)


@dataclass(frozen=True)
class SegmentReport:
    out: Path
    windows: int
    episodes: int
    input_width: int
    target_width: int
    fitted: tuple[str, ...]  # streams whose range was fitted now (and stored in the manifest)


def default_streams(dataset: Dataset) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Paper 002's inputs (palm, elbow) where the dataset has them, else the joints; the joints as targets."""
    streams = dataset.manifest.get("streams", {})
    inputs = PAPER_002_INPUTS if all(s in streams for s in PAPER_002_INPUTS) else PAPER_002_TARGETS
    return inputs, PAPER_002_TARGETS


def _ranges(dataset: Dataset, streams: Sequence[str], out_range: tuple[float, float]
            ) -> tuple[dict[str, MinMax], dict[str, MinMax]]:
    """(ranges for every stream, those among them fitted now)."""
    stored = load_normalization(dataset)
    reused = {s: stored[s] for s in streams if s in stored and stored[s].out_range == tuple(out_range)}
    missing = [s for s in streams if s not in reused]
    fitted = fit_minmax(dataset, missing, out_range=out_range) if missing else {}
    return {**reused, **fitted}, fitted


def segment_to_file(dataset: Dataset, out: str | os.PathLike[str], inputs: Sequence[str], targets: Sequence[str],
                    nx: int, ny: int | None = None, stride: int = 1, offset: int = 0, split: str | None = None,
                    normalize: bool = True, out_range: tuple[float, float] = (0.0, 1.0)) -> SegmentReport:
    """Windows of `dataset` into the new file `out`; returns what was written."""
    out = Path(out)
    ny = nx if ny is None else ny
    if out.exists():
        raise WindowError(f"{out}: exists already; choose another --out")
    if not out.parent.is_dir():
        raise WindowError(f"{out.parent}: no such directory")
    if not dataset.episodes:
        raise DatasetError(f"{dataset.root}: no episodes to cut windows from")
    check_streams(dataset, inputs, "input")
    check_streams(dataset, targets, "target")
    span = max(nx, offset + ny)
    for entry in dataset.episodes:  # before fitting anything: a too-long window is bad input
        if int(entry["length"]) < span:
            raise WindowError(f"{dataset.episode_path(entry)}: {entry['length']} frames, shorter than the "
                              f"window ({span} frames: --window {nx}, --target-window {ny})")
    streams = list(dict.fromkeys([*inputs, *targets]))
    ranges, fitted = _ranges(dataset, streams, out_range) if normalize else ({}, {})
    windows = segment_dataset(dataset, inputs, targets, nx, ny, stride, split, ranges or None, offset)
    names = {s: dataset.manifest["streams"][s]["names"] for s in streams}
    meta = {
        "dataset": dataset.root.name, "task": dataset.task, "rate_hz": dataset.rate_hz,
        "inputs": list(inputs), "targets": list(targets),
        "input_names": [n for s in inputs for n in names[s]], "target_names": [n for s in targets for n in names[s]],
        "nx": nx, "ny": ny, "stride": stride, "target_offset": offset, "split": split,
        "episodes": [{k: e.get(k) for k in ("file", "split", "length", "position", "speed")}
                     for e in dataset.episodes],
    }
    write_windows(windows, out, meta=meta, normalization=ranges)
    if fitted:
        store_normalization(dataset, fitted)
    return SegmentReport(out, len(windows), len(set(windows.episode.tolist())), windows.inputs.shape[2],
                         windows.targets.shape[2], tuple(fitted))
