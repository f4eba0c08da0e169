"""The dataset-level augmentation job: plan every output episode, make them in worker processes.

The plan fixes everything before any work starts: which episodes, in which
order (per source episode: the original, then each speed, then each warp),
and the file number of each output. Workers (spawn start method: a fork after
MuJoCo or EGL initialised can hang) each write finished episode files; the
parent enters them into the manifest in plan order. So the output is the same
for any number of workers, bit for bit: warps are drawn from
(seed, source episode index, warp index), not from a shared stream, and every
output episode keeps its parent's `created` (the time the data was recorded;
augmentation adds no wall-clock time to a file). Derived episodes keep their
parent's split, so a validation episode's speed variants never land in training.

The parent writes the manifest at most once a second (each write is two
fsyncs and the whole episode list). A killed job leaves finished episodes, at
most one `.partial` per worker, and a manifest at most a second behind;
`dpl repair` enters the finished episodes it missed (with split "train"; the
parent's split at augmentation time is in each derived episode's `derivation`).
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from augment.options import AugmentError, AugmentOptions
from augment.time_warp import random_warp
from augment.variant import Variant
from dpl_data.dataset import EPISODES, Dataset, episode_filename
from dpl_data.episode_reader import read_episode
from dpl_data.episode_writer import EpisodeWriter
from dpl_data.errors import DatasetError
from dpl_data.schema import camera_of, is_image

Progress = Callable[[int, int], None]
MANIFEST_KEYS_KEPT = ("stereo",)  # camera geometry survives resampling; normalization must be refitted
MANIFEST_INTERVAL_S = 1.0  # the parent rewrites dataset.json at most this often


@dataclass(frozen=True)
class SourceTask:
    """One source episode and what to make of it: (target file, variant) pairs, None for a plain copy.
    A worker reads the source once for all of them."""

    source: str
    parent: dict
    split: str
    outputs: tuple[tuple[str, Variant | None], ...]


@dataclass
class AugmentReport:
    out: Path
    originals: int = 0
    derived: int = 0
    frames: int = 0
    files: list[Path] = field(default_factory=list)


def default_output(source: Path) -> Path:
    """`data/<name>-aug` beside the source dataset."""
    return source.parent / f"{source.name}-aug"


def plan_tasks(dataset: Dataset, out: Path, options: AugmentOptions) -> list[SourceTask]:
    """Every output episode in order, grouped by source. Speed 1.0 without a filter is the original
    itself: it is made only when the originals are not copied."""
    entries = dataset.episodes
    if not entries:
        raise DatasetError(f"{dataset.root}: no episodes to augment")
    tasks: list[SourceTask] = []
    count = 0
    for index, entry in enumerate(entries):
        source = dataset.episode_path(entry)
        length = int(entry["length"])
        if options.time_warps and length < 2:
            raise AugmentError(f"{source}: {length} frame(s); a time warp needs at least 2")
        parent = {"dataset": dataset.root.name, "file": entry["file"], "split": entry.get("split", "train")}
        variants: list[Variant | None] = [None] if options.include_original else []
        for speed in options.speeds:
            variant = Variant("speed", speed=speed, filter_sigma_s=options.filter_sigma_s,
                              image_blend=options.image_blend)
            if not (variant.is_identity() and options.include_original):
                variants.append(variant)
        for warp_index in range(options.time_warps):
            seed = (options.seed, index, warp_index)
            warp = random_warp(length, np.random.default_rng(seed), options.min_speed, options.max_speed)
            variants.append(Variant("time_warp", warp=warp, warp_seed=seed,
                                    warp_range=(options.min_speed, options.max_speed),
                                    filter_sigma_s=options.filter_sigma_s, image_blend=options.image_blend))
        outputs = tuple((str(out / EPISODES / episode_filename(count + k)), v) for k, v in enumerate(variants))
        count += len(outputs)
        tasks.append(SourceTask(str(source), parent, entry.get("split", "train"), outputs))
    return tasks


def make_episodes(task: SourceTask) -> list[int]:
    """Write the output episodes of one source episode (in a worker process); returns their frame counts."""
    with read_episode(task.source) as episode:
        names = {name: info.names for name, info in episode.streams.items() if name != "time"}
        cameras = {camera_of(n): {k: v for k, v in episode.stream_attrs(n).items() if k not in ("names", "unit")}
                   for n in episode.streams if is_image(n)}
        attrs = dict(episode.attrs)
        streams = {name: episode[name] for name in episode.streams}
    return [_write(target, variant, streams, attrs, names, cameras, task.parent) for target, variant in task.outputs]


def _write(target: str, variant: Variant | None, streams: dict[str, np.ndarray], attrs: dict, names: dict,
           cameras: dict, parent: dict) -> int:
    attrs = dict(attrs)
    if variant is not None:
        rate_hz = float(attrs["rate_hz"])
        parent_length = len(streams["time"])
        streams, mean_speed = variant.derive(streams, rate_hz)
        parent = {**parent, "created": attrs["created"]}
        attrs.update(speed=float(attrs["speed"]) * mean_speed, source=variant.source_label(),
                     derivation=variant.derivation(parent, mean_speed, len(streams["time"]), parent_length, rate_hz))
    writer = EpisodeWriter(target, attrs, names=names, camera_info=cameras)
    try:
        writer.append_block(streams)
        writer.finish()
    except BaseException:
        writer.discard()
        raise
    return len(streams["time"])


def _run(tasks: list[SourceTask], workers: int) -> Iterator[list[int]]:
    if workers == 1 or len(tasks) == 1:
        yield from map(make_episodes, tasks)
        return
    context = multiprocessing.get_context("spawn")
    with context.Pool(processes=min(workers, len(tasks))) as pool:
        yield from pool.imap(make_episodes, tasks, chunksize=1)  # in plan order, whoever finishes first


def augment_dataset(dataset: Dataset, out: str | os.PathLike[str] | None, options: AugmentOptions,
                    progress: Progress | None = None) -> AugmentReport:
    """Write the augmented dataset `out` (default `<name>-aug` beside the source); it must not exist."""
    out = default_output(dataset.root) if out is None else Path(out)
    if out.exists():
        raise AugmentError(f"{out}: exists already; choose another --out")
    if not out.parent.is_dir():
        raise AugmentError(f"{out.parent}: no such directory")
    tasks = plan_tasks(dataset, out, options)
    result = Dataset.create(out, dataset.task, dataset.rate_hz)
    kept = {key: dataset.manifest[key] for key in MANIFEST_KEYS_KEPT if key in dataset.manifest}
    if kept:
        result.update(**kept)
    report = AugmentReport(out)
    pending: list[tuple[str, str]] = []
    last_write = time.monotonic()
    total = sum(len(task.outputs) for task in tasks)
    for task, frames in zip(tasks, _run(tasks, options.workers), strict=True):
        for (target, variant), length in zip(task.outputs, frames, strict=True):
            pending.append((target, task.split))
            report.files.append(Path(target))
            report.frames += length
            report.originals += variant is None
            report.derived += variant is not None
        # One manifest write a second at most: each costs two fsyncs and rewrites the whole list.
        if time.monotonic() - last_write >= MANIFEST_INTERVAL_S or len(report.files) == total:
            result.add_episodes([p for p, _ in pending], [s for _, s in pending])
            pending, last_write = [], time.monotonic()
        if progress is not None:
            progress(len(report.files), total)
    return report
