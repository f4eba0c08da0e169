"""`dpl view`: a contact sheet of an episode, camera frames over time above plots of its numeric streams."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dpl_data.episode_reader import read_episode  # noqa: E402
from dpl_data.errors import DplError  # noqa: E402
from dpl_data.input_paths import require_new_output  # noqa: E402


def render_contact_sheet(episode_path: str | os.PathLike[str], out: str | os.PathLike[str], columns: int = 8) -> Path:
    """Write a PNG: one row of `columns` evenly spaced frames per camera, then one plot per numeric stream."""
    out = require_new_output(out)
    if out.suffix.lower() != ".png":
        raise DplError(f"{out}: the contact sheet is a PNG; give a .png name")
    if not out.parent.is_dir():
        raise DplError(f"{out.parent}: no such directory")
    if columns < 1:
        raise DplError(f"columns must be >= 1, got {columns}")
    with read_episode(episode_path) as episode:
        time = episode["time"]
        cameras = episode.cameras
        numeric = [n for n in episode.numeric_streams if n != "time"]
        picks = np.unique(np.linspace(0, episode.length - 1, min(columns, episode.length)).round().astype(int))
        rows = len(cameras) + len(numeric)
        fig = plt.figure(figsize=(2.0 * len(picks) if cameras else 10, 1.8 * len(cameras) + 2.0 * len(numeric) + 0.6))
        grid = fig.add_gridspec(max(rows, 1), len(picks))
        for r, camera in enumerate(cameras):
            frames = episode.frames(camera)
            for c, k in enumerate(picks):
                ax = fig.add_subplot(grid[r, c])
                ax.imshow(frames[int(k)], interpolation="nearest")
                ax.set_xticks([])
                ax.set_yticks([])
                if r == 0:
                    ax.set_title(f"t={time[k]:.1f}s", fontsize=8)
                if c == 0:
                    ax.set_ylabel(camera, fontsize=8)
        for r, name in enumerate(numeric, start=len(cameras)):
            ax = fig.add_subplot(grid[r, :])
            values = episode[name]
            labels = episode.streams[name].names
            for d in range(values.shape[1]):
                ax.plot(time, values[:, d], lw=1, label=labels[d] if d < len(labels) else str(d))
            ax.set_ylabel(f"{name}\n[{episode.streams[name].unit}]", fontsize=7)
            ax.tick_params(labelsize=7)
            if values.shape[1] <= 9:
                ax.legend(fontsize=6, ncol=min(values.shape[1], 9), loc="upper right")
        attrs = episode.attrs
        fig.suptitle(f"{Path(episode_path).name}  task={attrs['task']}  position={attrs['position'] or 'free'}  "
                     f"success={attrs['success']}  {episode.length} frames @ {attrs['rate_hz']:g} Hz", fontsize=9)
        fig.tight_layout()
        tmp = out.with_name("." + out.name + ".tmp.png")
        fig.savefig(tmp, dpi=90)
        plt.close(fig)
        os.replace(tmp, out)
    return out
