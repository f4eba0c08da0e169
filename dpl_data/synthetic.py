"""Small synthetic datasets made through the public API: for the demo, tests and benchmarks.

The episodes look like a recording without needing a simulator: smooth joint
trajectories, a gripper that closes half-way, an end-effector path, and camera
frames with a coloured blob that moves with the arm, so images compress and
view like rendered ones rather than like noise.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dpl_data.dataset import Dataset

DEFAULT_CAMERAS: Mapping[str, tuple[int, int]] = {"left": (64, 64), "right": (64, 64)}


def synthetic_streams(frames: int, joints: int = 8, cameras: Mapping[str, tuple[int, int]] = DEFAULT_CAMERAS,
                      rate_hz: float = 10.0, seed: int = 0) -> dict[str, np.ndarray]:
    """Whole streams (T, ...) of one synthetic episode, with schema dtypes."""
    rng = np.random.default_rng(seed)
    time = np.arange(frames, dtype=np.float64) / rate_hz
    phase = np.linspace(0.0, 1.0, frames)[:, None]
    offsets = rng.uniform(-0.3, 0.3, joints)
    q = (offsets + 0.6 * np.sin(np.pi * phase * (1 + np.arange(joints) / joints))).astype(np.float32)
    gripper = (phase > 0.5).astype(np.float32)
    ee = np.concatenate([0.4 + 0.1 * np.cos(np.pi * phase), 0.2 * np.sin(np.pi * phase), 0.8 + 0.1 * phase], axis=1)
    streams: dict[str, np.ndarray] = {
        "time": time,
        "obs/joints": q,
        "obs/gripper": gripper,
        "obs/ee_pos": ee.astype(np.float32),
        "action/joints": np.roll(q, -1, axis=0),
        "action/gripper": np.roll(gripper, -1, axis=0),
    }
    colour = rng.integers(60, 255, 3)
    for k, (camera, (height, width)) in enumerate(cameras.items()):
        yy, xx = np.mgrid[0:height, 0:width]
        background = np.empty((height, width, 3), np.uint8)
        background[:] = (40 + 20 * k, 50, 70)
        background[yy > 0.7 * height] = (110, 90, 70)  # a table edge
        images = np.empty((frames, height, width, 3), np.uint8)
        for t in range(frames):
            cx = width * (0.2 + 0.6 * phase[t, 0]) + 3 * k
            cy = height * (0.5 - 0.2 * np.sin(np.pi * phase[t, 0]))
            blob = (xx - cx) ** 2 + (yy - cy) ** 2 < (0.12 * min(height, width)) ** 2
            frame = background.copy()
            frame[blob] = colour
            images[t] = frame
        streams[f"obs/images/{camera}"] = images
    return streams


def make_synthetic_dataset(root: str | os.PathLike[str], task: str = "towel", episodes: int = 3, frames: int = 50,
                           positions: str = "ACE", cameras: Mapping[str, tuple[int, int]] = DEFAULT_CAMERAS,
                           rate_hz: float = 10.0, seed: int = 0) -> Dataset:
    """A dataset directory of `episodes` synthetic episodes cycling through `positions`."""
    dataset = Dataset.create(Path(root), task, rate_hz)
    for index in range(episodes):
        streams = synthetic_streams(frames, cameras=cameras, rate_hz=rate_hz, seed=seed + index)
        position = positions[index % len(positions)] if positions else ""
        writer = dataset.new_episode({"position": position, "position_value": 0.1 * index, "seed": seed + index,
                                      "device": "synthetic", "source": "synthetic"})
        writer.append_block(streams)
        writer.finish(success=True)
    return Dataset(root)


if __name__ == "__main__":
    import sys

    target = sys.argv[1] if len(sys.argv) > 1 else "out/demo/synthetic"
    made = make_synthetic_dataset(target)
    print(f"wrote {len(made.episodes)} synthetic episodes to {made.root}")
