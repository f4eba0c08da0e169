"""`dpl repair`: salvage or drop the `.partial` a killed writer left, then rebuild the manifest.

A SIGKILL can land anywhere in a block write, so the salvage trusts only what
is consistent: the shortest stream, cut further to the prefix in which `time`
strictly increases (unwritten frames read back as the fill value 0, and `time`
is written last in each block), and in which every numeric value is finite.
The salvaged frames become a new finished episode with `success=False` and
`source=repair`; the partial is removed only after that episode is on disk.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from dpl_data.dataset import EPISODES, Dataset, episode_filename, next_episode_index
from dpl_data.episode_reader import HDF5_LIBRARY_ERRORS, decode_attribute, frames_the_file_holds
from dpl_data.episode_writer import PARTIAL_SUFFIX, EpisodeWriter, final_path
from dpl_data.errors import DatasetError, DplError
from dpl_data.input_paths import DIRECTORY, path_kind, require_directory
from dpl_data.killed_writer_file import open_killed_writer_file
from dpl_data.schema import ATTRIBUTE_TYPES, is_image

SALVAGE_SUFFIX = ".salvage"


@dataclass
class RepairReport:
    """What `repair_dataset` did: salvaged (partial, episode, frames), dropped (partial, why)."""

    salvaged: list[tuple[str, str, int]] = field(default_factory=list)
    dropped: list[tuple[str, str]] = field(default_factory=list)
    episodes: int = 0


def _open_partial(path: Path) -> h5py.File | None:
    """Open a killed writer's file: as a closed file, else as SWMR (killed while writing); None if neither.

    A writer turns SWMR on before its first frame, so the only dpl partial that
    opens neither way is one killed before any frame: nothing to salvage.
    """
    for opener in (lambda: h5py.File(path, "r"), lambda: open_killed_writer_file(path)):
        try:
            return opener()
        except HDF5_LIBRARY_ERRORS:
            continue
    return None


def _consistent_prefix(file: h5py.File) -> tuple[int, dict[str, h5py.Dataset]]:
    datasets: dict[str, h5py.Dataset] = {}
    file.visititems(lambda name, item: datasets.__setitem__(name, item) if isinstance(item, h5py.Dataset) else None)
    if "time" not in datasets:
        return 0, datasets
    # What the file really holds bounds what is read: a kill mid-block leaves a stream resized but unwritten,
    # and a forged file may declare 2**31 frames; its flushed frames always lie within the file.
    file_size = os.fstat(file.id.get_vfd_handle()).st_size
    length = min(min(d.shape[0], frames_the_file_holds(d, file_size)) for d in datasets.values())
    time = datasets["time"][:length]
    increasing = np.flatnonzero(np.diff(time) <= 0)
    if increasing.size:
        length = int(increasing[0]) + 1
    if length and not np.isfinite(time[0]):
        return 0, datasets
    for name, dataset in datasets.items():
        if not is_image(name) and length:
            values = dataset[:length]
            bad = np.flatnonzero(~np.all(np.isfinite(values.reshape(length, -1)), axis=1))
            if bad.size:
                length = int(bad[0])
    return length, datasets


def salvage_partial(partial: Path, target: Path) -> int:
    """Copy the consistent frames of `partial` into the finished episode `target`; returns frames."""
    file = _open_partial(partial)
    if file is None:
        return 0
    with file:
        length, datasets = _consistent_prefix(file)
        if length == 0:
            return 0
        attrs = {k: decode_attribute(v) for k, v in file.attrs.items() if k in ATTRIBUTE_TYPES}
        attrs.update(success=False, source="repair")
        names = {n: [str(x) for x in decode_attribute(d.attrs["names"])]
                 for n, d in datasets.items() if "names" in d.attrs and n != "time"}
        cameras = {}
        for name, dataset in datasets.items():
            if is_image(name):
                info = {k: dataset.attrs[k] for k in ("fovy", "pos", "quat") if k in dataset.attrs}
                cameras[name.rsplit("/", 1)[-1]] = {k: np.asarray(v).tolist() for k, v in info.items()}
        writer = EpisodeWriter(target, attrs, names=names, camera_info=cameras)
        try:
            writer.copy_from(datasets, length)
            writer.finish()
        except BaseException:
            writer.discard()
            raise
    return length


def repair_dataset(root: str | os.PathLike[str], drop_partial: bool = False) -> RepairReport:
    """Salvage (or with `drop_partial`, delete) every partial episode, then rebuild `dataset.json`."""
    root = require_directory(root, "a dataset directory", DatasetError)
    episodes_dir = root / EPISODES
    if path_kind(episodes_dir) != DIRECTORY:
        raise DatasetError(f"{root}: no {EPISODES}/ directory; not a dataset")
    Dataset.check_rebuildable(root)  # refuse before salvaging anything, so a refusal writes nothing
    for folder in (root, episodes_dir):
        if not os.access(folder, os.W_OK):
            raise DatasetError(f"{folder}: not writable (permission denied); repair writes episodes and the manifest")
    report = RepairReport()
    # A partial being salvaged is renamed to .salvage first: the salvaged episode's own writer
    # needs the .partial name, and a repair killed half-way is picked up by the next one.
    salvaging = sorted(episodes_dir.glob(".*.h5" + SALVAGE_SUFFIX))
    partials = sorted(episodes_dir.glob(".*.h5.partial")) + salvaging
    for partial in partials:
        label = str(partial.relative_to(root))
        source_name = partial.name.removesuffix(SALVAGE_SUFFIX)
        if source_name != partial.name:
            source_name += PARTIAL_SUFFIX
        final = final_path(partial.with_name(source_name))
        if final.exists() and os.path.samefile(final, partial):
            partial.unlink()  # killed between the rename's link and unlink: the episode is complete
            report.dropped.append((label, "already finished"))
            continue
        if drop_partial:
            partial.unlink()
            report.dropped.append((label, "dropped on request"))
            continue
        work = partial if partial.name.endswith(SALVAGE_SUFFIX) else partial.with_name(
            partial.name.removesuffix(PARTIAL_SUFFIX) + SALVAGE_SUFFIX)
        os.replace(partial, work)
        target = final if not final.exists() else episodes_dir / episode_filename(next_episode_index(episodes_dir))
        try:
            frames, why = salvage_partial(work, target), "no complete frames to salvage"
        except (DplError, *HDF5_LIBRARY_ERRORS) as exc:  # damaged beyond its consistent prefix: drop, say why
            frames, why = 0, f"unreadable ({exc.__class__.__name__}: {str(exc)[:120]})"
        work.unlink()
        if frames:
            report.salvaged.append((label, str(target.relative_to(root)), frames))
        else:
            report.dropped.append((label, why))
    dataset = Dataset.rebuild(root)
    report.episodes = len(dataset.manifest["episodes"])
    return report

