"""Episode I/O throughput against np.save / np.load of the same arrays, measured in the same run.

Two episodes from the papers: 200 frames of stereo 64x64 (towel, paper 001) and
450 frames of 65x40 (stack, paper 000). Writing goes through EpisodeWriter one
frame at a time, as a recorder does, including finish() (fsync + rename), and
with append_block (whole arrays, as converters and augmenters write); the
reference np.save writes one .npy per stream, and is timed with and without an
fsync so that the ratio compares like with like. Reading loads every stream,
images included, and is also compared with bare h5py reading the same episode
file (the reader's own overhead: goal within 10 %). MCAP export (PNG images)
is timed against np.save too.

Usage: python bench/io.py [--repeats 5] [--layouts]   (--layouts also times other image layouts)
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dpl_data import storage_layout
from dpl_data.episode_reader import read_episode
from dpl_data.episode_writer import EpisodeWriter, fsync_path
from dpl_data.mcap_export import write_episode_mcap
from dpl_data.synthetic import synthetic_streams

GOAL_WRITE = 0.5
GOAL_READ = 0.8
GOAL_READER_VS_H5PY = 0.9  # the reader's checks may cost at most 10 % over bare h5py on the same file
PAIR_REPEATS = 20  # the reader-vs-h5py pair runs this many times `--repeats`
CASES = {
    "towel 200 x stereo 64x64": dict(frames=200, joints=8, cameras={"left": (64, 64), "right": (64, 64)}),
    "stack 450 x 65x40": dict(frames=450, joints=3, cameras={"head": (40, 65)}),
}


def timed(fn: Callable[[], object], repeats: int, setup: Callable[[], object] | None = None) -> float:
    """Median seconds of `fn` over `repeats` runs, each after `setup`."""
    times = []
    for _ in range(repeats):
        if setup:
            setup()
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def timed_pair(first: Callable[[], object], second: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median CPU seconds of two functions run alternately: on a shared machine the load drifts, and
    alternating exposes both to the same drift; CPU time (process_time) leaves out time spent descheduled."""
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(repeats):
        for fn, out in ((first, times[0]), (second, times[1])):
            start = time.process_time()
            fn()
            out.append(time.process_time() - start)
    return statistics.median(times[0]), statistics.median(times[1])


def npy_save(streams: dict[str, np.ndarray], folder: Path, sync: bool) -> None:
    for name, values in streams.items():
        path = folder / (name.replace("/", "_") + ".npy")
        np.save(path, values)
        if sync:
            fsync_path(path)


def npy_load(streams: dict[str, np.ndarray], folder: Path) -> None:
    for name in streams:
        np.load(folder / (name.replace("/", "_") + ".npy"))


def h5py_write(streams: dict[str, np.ndarray], path: Path) -> None:
    """The floor: bare h5py writing whole arrays in one go (no frames, no SWMR, no checks), then fsync."""
    import h5py

    with h5py.File(path, "w") as f:
        for name, values in streams.items():
            f.create_dataset(name, data=values)
    fsync_path(path)


def h5py_read(streams: dict[str, np.ndarray], path: Path) -> None:
    import h5py

    with h5py.File(path, "r") as f:
        for name in streams:
            f[name][()]


def dpl_write(streams: dict[str, np.ndarray], path: Path) -> None:
    writer = EpisodeWriter(path, {"task": "bench", "rate_hz": 10.0})
    names = list(streams)
    for i in range(len(streams["time"])):
        writer.append({name: streams[name][i] for name in names})
    writer.finish(success=True)


def dpl_write_block(streams: dict[str, np.ndarray], path: Path) -> None:
    writer = EpisodeWriter(path, {"task": "bench", "rate_hz": 10.0})
    writer.append_block(streams)
    writer.finish(success=True)


def dpl_read(path: Path) -> None:
    with read_episode(path) as episode:
        for name in episode.streams:
            episode[name]


def clear(folder: Path) -> None:
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)


def bench_case(label: str, streams: dict[str, np.ndarray], work: Path, repeats: int) -> dict[str, float]:
    megabytes = sum(v.nbytes for v in streams.values()) / 1e6
    npy_dir, h5_dir = work / "npy", work / "h5"
    h5_path = h5_dir / "episode_000000.h5"
    ref_write = timed(lambda: npy_save(streams, npy_dir, sync=False), repeats, lambda: clear(npy_dir))
    ref_write_sync = timed(lambda: npy_save(streams, npy_dir, sync=True), repeats, lambda: clear(npy_dir))
    ref_read = timed(lambda: npy_load(streams, npy_dir), repeats)
    bare_path = work / "bare.h5"
    bare_write = timed(lambda: h5py_write(streams, bare_path), repeats, lambda: bare_path.unlink(missing_ok=True))
    bare_read = timed(lambda: h5py_read(streams, bare_path), repeats)
    write = timed(lambda: dpl_write(streams, h5_path), repeats, lambda: clear(h5_dir))
    write_block = timed(lambda: dpl_write_block(streams, h5_path), repeats, lambda: clear(h5_dir))
    read = timed(lambda: dpl_read(h5_path), repeats)
    # The reader against its floor, bare h5py reading the same episode file: alternated, CPU time, many runs
    # (a read takes ~2 ms, and the 10 % it may cost is smaller than a shared machine's run-to-run scatter).
    same_file_cpu, read_cpu = timed_pair(lambda: h5py_read(streams, h5_path), lambda: dpl_read(h5_path),
                                         PAIR_REPEATS * repeats)
    same_file_read = timed(lambda: h5py_read(streams, h5_path), repeats)  # wall clock, as every other line
    size = h5_path.stat().st_size / 1e6
    print(f"\n{label}: {megabytes:.1f} MB of arrays, episode file {size:.1f} MB")
    print(f"  np.save            {megabytes / ref_write:8.0f} MB/s   "
          f"(with fsync {megabytes / ref_write_sync:6.0f} MB/s)")
    print(f"  EpisodeWriter      {megabytes / write:8.0f} MB/s   ratio {ref_write / write:5.2f}x np.save, "
          f"{ref_write_sync / write:5.2f}x np.save+fsync  (goal >= {GOAL_WRITE}x)")
    print(f"  append_block       {megabytes / write_block:8.0f} MB/s   ratio {ref_write / write_block:5.2f}x "
          f"np.save, {ref_write_sync / write_block:5.2f}x np.save+fsync  (whole arrays: converters, augment)")
    print(f"  bare h5py write    {megabytes / bare_write:8.0f} MB/s   ratio {ref_write_sync / bare_write:5.2f}x "
          "np.save+fsync  (whole arrays at once, contiguous: the HDF5 floor)")
    print(f"  np.load            {megabytes / ref_read:8.0f} MB/s")
    print(f"  bare h5py read     {megabytes / bare_read:8.0f} MB/s   ratio {ref_read / bare_read:5.2f}x np.load  "
          "(the HDF5 floor)")
    print(f"  h5py, same file    {megabytes / same_file_read:8.0f} MB/s   ratio {ref_read / same_file_read:5.2f}x "
          "np.load  (bare h5py reading the episode file itself)")
    print(f"  read_episode       {megabytes / read:8.0f} MB/s   ratio {ref_read / read:5.2f}x np.load  "
          f"(goal >= {GOAL_READ}x)")
    print(f"  reader overhead    read_episode at {same_file_cpu / read_cpu:5.2f}x bare h5py on the same file  "
          f"(CPU time, alternated, {PAIR_REPEATS * repeats} runs each; goal >= {GOAL_READER_VS_H5PY}x)")
    result = {"write_ratio": ref_write_sync / write, "write_ratio_nosync": ref_write / write,
              "read_ratio": ref_read / read, "bare_read_ratio": ref_read / bare_read,
              "reader_vs_h5py": same_file_cpu / read_cpu}
    mcap_path = work / "episode_000000.mcap"
    export = timed(lambda: _mcap_export(h5_path, mcap_path), repeats, lambda: mcap_path.unlink(missing_ok=True))
    print(f"  MCAP export (PNG)  {megabytes / export:8.0f} MB/s   ratio {ref_write / export:5.2f}x np.save, "
          f"{ref_write_sync / export:5.2f}x np.save+fsync, file {mcap_path.stat().st_size / 1e6:.1f} MB")
    export_jpeg = timed(lambda: _mcap_export(h5_path, mcap_path, 90), repeats,
                        lambda: mcap_path.unlink(missing_ok=True))
    print(f"  MCAP export (JPEG) {megabytes / export_jpeg:8.0f} MB/s   ratio {ref_write / export_jpeg:5.2f}x np.save, "
          f"file {mcap_path.stat().st_size / 1e6:.1f} MB (quality 90)")
    result["mcap_ratio"] = ref_write_sync / export
    return result


def _mcap_export(h5_path: Path, mcap_path: Path, jpeg_quality: int | None = None) -> None:
    with read_episode(h5_path) as episode:
        write_episode_mcap(episode, mcap_path, jpeg_quality=jpeg_quality)


def bench_layouts(streams: dict[str, np.ndarray], work: Path, repeats: int) -> None:
    """Image chunking/compression alternatives, to justify storage_layout's choice."""
    original = (storage_layout.IMAGE_CHUNK_FRAMES, storage_layout.IMAGE_COMPRESSION)
    print("\n  image layout          write ms   read ms   file MB")
    for chunk, compression in ((1, None), (16, None), (1, "lzf"), (16, "lzf"), (1, "gzip")):
        storage_layout.IMAGE_CHUNK_FRAMES, storage_layout.IMAGE_COMPRESSION = chunk, compression
        h5_dir = work / "layout"
        path = h5_dir / "episode_000000.h5"
        write = timed(lambda p=path: dpl_write(streams, p), repeats, lambda d=h5_dir: clear(d))
        read = timed(lambda p=path: dpl_read(p), repeats)
        print(f"  chunk {chunk:>2} {str(compression):>5}       {write * 1e3:7.1f}   {read * 1e3:7.1f}   "
              f"{path.stat().st_size / 1e6:6.2f}")
    storage_layout.IMAGE_CHUNK_FRAMES, storage_layout.IMAGE_COMPRESSION = original


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--layouts", action="store_true", help="also time other image chunk/compression layouts")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="dpl-bench-io-"))
    failed = []
    try:
        for label, case in CASES.items():
            streams = synthetic_streams(case["frames"], joints=case["joints"], cameras=case["cameras"])
            result = bench_case(label, streams, work, args.repeats)
            if result["write_ratio"] < GOAL_WRITE:
                failed.append(f"{label}: write {result['write_ratio']:.2f}x < {GOAL_WRITE}x")
            if result["reader_vs_h5py"] < GOAL_READER_VS_H5PY:
                failed.append(f"{label}: reader {result['reader_vs_h5py']:.2f}x bare h5py < {GOAL_READER_VS_H5PY}x")
            if result["read_ratio"] < GOAL_READ:
                failed.append(f"{label}: read {result['read_ratio']:.2f}x < {GOAL_READ}x")
            if args.layouts:
                bench_layouts(streams, work, args.repeats)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print("\n" + ("goals met" if not failed else "goals missed: " + "; ".join(failed)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
