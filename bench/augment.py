"""`dpl augment` throughput: episodes/s with 1 and 2 workers, against a plain np.interp loop, same run.

The data: 30 synthetic stereo 64x64 episodes of 200 frames (paper 001's towel
shape), resampled to two speeds (0.5 and 1.5, so 60 output episodes, originals
left out). The job reads each episode from disk, resamples it (linear for
joints and positions, nearest for grippers and images), and writes a finished
episode (append_block, fsync, atomic rename) plus its manifest entry.

The reference does the same arithmetic the plainest way, on the same arrays
already in memory: per output episode, one np.interp per numeric column and
the nearest frame of each image by index. It is timed bare, and with the
results written as .npy files with an fsync (what a durable write costs at
least), so the ratio can be read either way.

Goals (issue 7): 2 workers at least 1.8x of 1 worker; 1 worker at least 0.8x
of the reference. Run on a quiet machine: `uptime` is printed first, since a
shared machine depresses the 2-worker figure.

The job writes about 390 MB (fsynced) per run; on a disk that is the bound,
for both worker counts and for the reference with np.save + fsync alike.
`--dir /dev/shm` writes to memory instead (fsync costs nothing there), which
shows how the job itself scales with workers.

Usage: python bench/augment.py [--episodes 30] [--frames 200] [--repeats 2] [--dir DIR]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

# Run as `python bench/augment.py`, this file's folder heads sys.path and its name hides the augment package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from augment.job import augment_dataset  # noqa: E402
from augment.options import AugmentOptions  # noqa: E402
from dpl_data.dataset import Dataset  # noqa: E402
from dpl_data.episode_writer import fsync_path  # noqa: E402
from dpl_data.schema import is_image  # noqa: E402
from dpl_data.synthetic import make_synthetic_dataset  # noqa: E402

SPEEDS = (0.5, 1.5)
GOAL_SPEEDUP = 1.8
GOAL_RATIO = 0.8


def reference(episodes: list[dict[str, np.ndarray]], rate_hz: float, out: Path | None) -> None:
    """np.interp per numeric column, nearest frame per image; optionally np.save + fsync of each result."""
    for k, streams in enumerate(episodes):
        time_s = streams["time"]
        for speed in SPEEDS:
            frames = int(np.floor(len(time_s) / speed + 0.5))
            new_time = np.minimum(time_s[0] + np.arange(frames) * speed / rate_hz, time_s[-1])
            nearest = np.rint(np.interp(new_time, time_s, np.arange(len(time_s)))).astype(np.int64)
            result = {"time": time_s[0] + np.arange(frames) / rate_hz}
            for name, values in streams.items():
                if name == "time":
                    continue
                if is_image(name) or name.endswith("gripper"):
                    result[name] = values[nearest]
                else:
                    flat = values.reshape(len(time_s), -1)
                    columns = [np.interp(new_time, time_s, flat[:, j]) for j in range(flat.shape[1])]
                    result[name] = np.stack(columns, axis=1).astype(values.dtype)
            if out is not None:
                for name, values in result.items():
                    path = out / f"{k}_{speed}_{name.replace('/', '_')}.npy"
                    np.save(path, values)
                    fsync_path(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--dir", type=Path, default=None,
                        help="where to write (default: the system's temp dir; /dev/shm takes the disk out)")
    args = parser.parse_args()
    print(f"load average (1, 5, 15 min): {os.getloadavg()}; {os.cpu_count()} CPUs")
    work = Path(tempfile.mkdtemp(prefix="dpl-bench-augment-", dir=args.dir))
    print(f"writing under {work}")
    try:
        source = make_synthetic_dataset(work / "source", episodes=args.episodes, frames=args.frames,
                                        cameras={"left": (64, 64), "right": (64, 64)})
        arrays = []
        for episode in source.iter_episodes():
            arrays.append({name: episode[name] for name in episode.streams})
        outputs = args.episodes * len(SPEEDS)
        print(f"{args.episodes} episodes x {args.frames} frames, stereo 64x64, speeds {SPEEDS}: "
              f"{outputs} output episodes; median of {args.repeats} runs")
        reference_times: dict[str, list[float]] = {"reference": [], "reference + np.save/fsync": []}
        for repeat in range(args.repeats):
            start = time.perf_counter()
            reference(arrays, source.rate_hz, None)
            reference_times["reference"].append(time.perf_counter() - start)
            npy = work / f"npy{repeat}"
            npy.mkdir()
            start = time.perf_counter()
            reference(arrays, source.rate_hz, npy)
            reference_times["reference + np.save/fsync"].append(time.perf_counter() - start)
            shutil.rmtree(npy)
        rates = {key: outputs / statistics.median(values) for key, values in reference_times.items()}
        for key, rate in rates.items():
            print(f"  {key:36s} {rate:7.1f} episodes/s")
        # nearest images: bound by writing; --image-blend: ~10x the arithmetic, bound by the CPU
        for label, blend in (("dpl augment", False), ("dpl augment --image-blend", True)):
            per_workers = {}
            for workers in (1, 2):
                times, cpu = [], []
                for repeat in range(args.repeats):
                    options = AugmentOptions(speeds=SPEEDS, include_original=False, workers=workers,
                                             image_blend=blend)
                    before, start = os.times(), time.perf_counter()
                    augment_dataset(Dataset(source.root), work / f"aug{blend}{workers}{repeat}", options)
                    times.append(time.perf_counter() - start)
                    after = os.times()
                    cpu.append(sum(after[:4]) - sum(before[:4]))
                    shutil.rmtree(work / f"aug{blend}{workers}{repeat}")
                per_workers[workers] = outputs / statistics.median(times)
                print(f"  {label + f', {workers} worker' + ('s' if workers > 1 else ''):36s} "
                      f"{per_workers[workers]:7.1f} episodes/s  (CPU {statistics.median(cpu):.1f} s "
                      f"for {statistics.median(times):.1f} s wall)")
            print(f"    2 workers / 1 worker: {per_workers[2] / per_workers[1]:.2f}x (goal >= {GOAL_SPEEDUP}x); "
                  f"1 worker / reference: {per_workers[1] / rates['reference']:.2f}x, "
                  f"/ reference with np.save+fsync: {per_workers[1] / rates['reference + np.save/fsync']:.2f}x "
                  f"(goal >= {GOAL_RATIO}x)")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
