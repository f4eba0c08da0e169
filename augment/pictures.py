"""The README's picture of speed augmentation: one episode's joints at several speeds.

`python -m augment.pictures EPISODE.h5 --out docs/augment_speeds.png [--speeds 0.5,1.0,1.5]`
plots each joint over time, one panel per speed on a common time axis, with the
gripper as the step it is resampled as; what a person looks at before trusting
the resampling.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from augment.options import parse_speeds  # noqa: E402
from augment.variant import Variant  # noqa: E402
from dpl_data.episode_reader import read_episode  # noqa: E402


def draw_speeds(episode_path: Path, speeds: Sequence[float], out: Path, stream: str = "obs/joints") -> Path:
    """One panel per speed: `stream`'s dimensions over time [s], the gripper (if any) dashed on a second axis."""
    with read_episode(episode_path) as episode:
        streams = {name: episode[name] for name in episode.numeric_streams}
        names = episode.streams[stream].names
        rate_hz = float(episode.attrs["rate_hz"])
        title = f"{episode.attrs['task']} episode, position {episode.attrs['position'] or '-'}"
    figure, axes = plt.subplots(len(speeds), 1, figsize=(8, 2.2 * len(speeds)), sharex=True, squeeze=False)
    for axis, speed in zip(axes[:, 0], speeds, strict=True):
        derived, _ = Variant("speed", speed=speed).derive(streams, rate_hz)
        time = derived["time"] - derived["time"][0]
        for column, name in enumerate(names):
            axis.plot(time, derived[stream][:, column], linewidth=1.2, label=name)
        if "obs/gripper" in derived:
            twin = axis.twinx()
            twin.step(time, derived["obs/gripper"][:, 0], "k--", where="mid", linewidth=1.0)
            twin.set_ylim(-0.05, 1.05)
            twin.set_ylabel("gripper")
        axis.set_ylabel(f"{stream.split('/')[-1]} [rad]")
        axis.set_title(f"speed {speed:g}x: {len(time)} frames at {rate_hz:g} Hz", fontsize=9, loc="left")
        axis.grid(alpha=0.3)
    figure.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=7, ncol=min(len(names), 4),
                  loc="lower center")
    axes[-1, 0].set_xlabel("time [s]")
    figure.suptitle(f"{title}: `dpl augment --speeds` (linear joints, nearest gripper)", fontsize=10)
    figure.tight_layout(rect=(0, 0.07, 1, 1))  # room for two legend rows of joint names
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=110)
    plt.close(figure)
    return out


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episode", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--speeds", default="0.5,1.0,1.5")
    args = parser.parse_args(argv)
    print(draw_speeds(args.episode, parse_speeds(args.speeds), args.out))


if __name__ == "__main__":
    main()
