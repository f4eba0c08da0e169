"""Stereo overlap calibration by sliding MSE (paper 001, Sec. III-F and Fig. 2).

Paper 001 finds the columns that its left and right head cameras share "by
sliding the left and right images over each other by one pixel at a time and
identifying the displacement that minimizes the mean squared error between
overlapping regions"; 41 of 64 columns with its ZED 2. The overlap of k columns
is the right k columns of the left image over the left k columns of the right
image (cameras side by side, the left one to the left). We also allow a small
vertical shift dy (left row y + dy over right row y), since a real head's
cameras are rarely perfectly level; the search takes the (k, dy) with the least
MSE over the overlapping region, k from `min_columns` up to the full width
(very narrow overlaps can match by chance).

Over a dataset the shift is found on a sample of frames spread evenly over all
episodes; the manifest's `stereo` holds the median (`overlap_px`,
`vertical_offset_px`) and the spread over frames (standard deviation, min, max).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dpl_data.dataset import Dataset
from dpl_data.errors import DatasetError, DplError

DEFAULT_SAMPLE_FRAMES = 20
DEFAULT_MAX_VERTICAL_PX = 3
MANIFEST_KEY = "stereo"


class StereoError(DplError):
    """The dataset has no stereo pair to calibrate, or the images do not fit together."""


@dataclass(frozen=True)
class StereoMatch:
    """One frame pair's best shift: overlapping columns, vertical offset [px] (left row y + dy over right
    row y), and the MSE over the overlap (in squared 8-bit intensity)."""

    overlap_px: int
    vertical_offset_px: int
    mse: float


@dataclass(frozen=True)
class StereoCalibration:
    left: str
    right: str
    width_px: int
    overlap_px: int
    spread_px: float
    min_overlap_px: int
    max_overlap_px: int
    vertical_offset_px: int
    vertical_spread_px: float
    frames: int
    mse: float
    method: str = "sliding MSE (paper 001, Fig. 2)"

    def to_dict(self) -> dict:
        return asdict(self)


def _overlap_mse(left: np.ndarray, right: np.ndarray, k: int, dy: int) -> float:
    height, width = left.shape[:2]
    rows_left = slice(max(dy, 0), height + min(dy, 0))
    rows_right = slice(max(-dy, 0), height - max(dy, 0))
    diff = left[rows_left, width - k:] - right[rows_right, :k]
    return float(np.mean(diff * diff))


def match_pair(left: np.ndarray, right: np.ndarray, min_columns: int | None = None,
               max_vertical_px: int = DEFAULT_MAX_VERTICAL_PX) -> StereoMatch:
    """The (overlap, vertical offset) of least MSE for one (H, W, C) or (H, W) image pair."""
    if left.shape != right.shape:
        raise StereoError(f"left images are {left.shape[:2]}, right ones {right.shape[:2]}: not a stereo pair")
    height, width = left.shape[:2]
    min_columns = max(1, width // 4) if min_columns is None else int(min_columns)
    max_vertical_px = min(int(max_vertical_px), height // 4)
    left, right = left.astype(np.float64), right.astype(np.float64)
    best = StereoMatch(0, 0, np.inf)
    for dy in range(-max_vertical_px, max_vertical_px + 1):
        for k in range(min_columns, width + 1):
            mse = _overlap_mse(left, right, k, dy)
            if mse < best.mse:  # strict: a tie keeps the shift found first
                best = StereoMatch(k, dy, mse)
    return best


def sample_frames(lengths: list[int], count: int) -> list[tuple[int, int]]:
    """(episode, frame) pairs spread evenly over the concatenated episodes; at most `count`."""
    total = sum(lengths)
    if total == 0:
        return []
    picks = np.unique(np.round(np.linspace(0, total - 1, min(count, total))).astype(np.int64))
    starts = np.cumsum([0, *lengths])
    pairs = []
    for index in picks:
        episode = int(np.searchsorted(starts, index, side="right") - 1)
        pairs.append((episode, int(index - starts[episode])))
    return pairs


def calibrate_stereo(dataset: Dataset, left: str = "left", right: str = "right",
                     frames: int = DEFAULT_SAMPLE_FRAMES, min_columns: int | None = None,
                     max_vertical_px: int = DEFAULT_MAX_VERTICAL_PX) -> StereoCalibration:
    """Match a sample of frames of cameras `left` and `right`; the median shift and its spread."""
    entries = dataset.episodes
    if not entries:
        raise DatasetError(f"{dataset.root}: no episodes to calibrate on")
    cameras = sorted(n.split("/", 2)[2] for n in dataset.manifest.get("streams", {}) if n.startswith("obs/images/"))
    missing = [c for c in (left, right) if c not in cameras]
    if missing or left == right:
        raise StereoError(f"{dataset.root}: calibrate-stereo needs two cameras --left {left} --right {right}; "
                          f"the dataset has {', '.join(cameras) or 'no cameras'}")
    if frames < 1:
        raise StereoError(f"--frames must be >= 1, got {frames}")
    matches = []
    for episode_index, frame in sample_frames([int(e["length"]) for e in entries], frames):
        with dataset.open_episode(entries[episode_index]) as episode:
            matches.append(match_pair(episode.frames(left)[frame], episode.frames(right)[frame],
                                      min_columns, max_vertical_px))
    overlaps = np.array([m.overlap_px for m in matches])
    offsets = np.array([m.vertical_offset_px for m in matches])
    width = int(dataset.manifest["streams"][f"obs/images/{left}"]["shape"][1])
    return StereoCalibration(
        left=left, right=right, width_px=width,
        overlap_px=int(np.round(np.median(overlaps))), spread_px=float(overlaps.std()),
        min_overlap_px=int(overlaps.min()), max_overlap_px=int(overlaps.max()),
        vertical_offset_px=int(np.round(np.median(offsets))), vertical_spread_px=float(offsets.std()),
        frames=len(matches), mse=float(np.mean([m.mse for m in matches])),
    )


def store_stereo(dataset: Dataset, calibration: StereoCalibration) -> None:
    """Write the calibration into the manifest's `stereo`."""
    dataset.update(**{MANIFEST_KEY: calibration.to_dict()})
