"""A dataset directory: `episodes/*.h5` plus the manifest `dataset.json`.

The manifest is derived data: every field of an episode entry is read from the
episode file, so `rebuild()` (what `dpl repair` runs) can always make it anew.
It is written atomically (temp file + fsync + rename) under an exclusive lock
on `DATASET/.lock`, so two writers never interleave and a killed one leaves
either the old manifest or the new one. Keys that later steps add (`stereo`,
`normalization`, ...) survive a rebuild.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import numpy as np

from dpl_data.dataset_lock import LOCK_TIMEOUT_S, hold_lock
from dpl_data.episode_reader import Episode, read_episode
from dpl_data.episode_writer import EpisodeWriter, fsync_path
from dpl_data.errors import DatasetError, DplError, SchemaError
from dpl_data.input_paths import DIRECTORY, FILE, MISSING, path_kind, require_directory, require_file
from dpl_data.manifest_schema import check_manifest, positive_number
from dpl_data.schema import stream_difference

MANIFEST = "dataset.json"
LOCK = ".lock"
EPISODES = "episodes"
MANIFEST_VERSION = 1
SPLITS = ("train", "valid", "test")
EPISODE_NAME = re.compile(r"^episode_(\d{6,})\.h5$")


def _inside_episodes(root: Path, file: str) -> Path:
    """The path of a manifest's episode file, refused if it (or a symlink it is) leaves `root/episodes`."""
    path = (root / file).resolve()
    if not path.is_relative_to((root / EPISODES).resolve()):
        raise DatasetError(f"{root / MANIFEST}: episode path {file!r} leaves the dataset directory "
                           "(or links outside the dataset)")
    return path


def episode_filename(index: int) -> str:
    return f"episode_{index:06d}.h5"


def next_episode_index(episodes_dir: Path) -> int:
    """One past the highest episode number in `episodes_dir`: finished, partial or being salvaged."""
    numbers = [-1]
    for path in episodes_dir.glob("*episode_*.h5*"):
        match = re.fullmatch(r"\.?episode_(\d+)\.h5(\..+)?", path.name)
        if match:
            numbers.append(int(match.group(1)))
    return max(numbers) + 1


def write_json_atomic(path: Path, content: Mapping[str, Any]) -> None:
    """Write JSON so that a reader sees the old file or the new one, never half of one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            json.dump(content, handle, indent=2, sort_keys=False)
            handle.write("\n")
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        fsync_path(path.parent)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _entry_for(episode: Episode, file: str, split: str) -> dict[str, Any]:
    attrs = episode.attrs
    return {
        "file": file,
        "length": episode.length,
        "position": attrs["position"],
        "position_value": attrs["position_value"],
        "success": attrs["success"],
        "speed": attrs["speed"],
        "seed": attrs["seed"],
        "source": attrs["source"],
        "split": split,
    }


def _streams_of(episode: Episode) -> dict[str, Any]:
    return {
        name: {"shape": list(info.shape), "dtype": str(info.dtype), "names": info.names, "unit": info.unit}
        for name, info in sorted(episode.streams.items())
    }


class Dataset:
    """An open dataset directory. `Dataset.create` makes one, `Dataset(root)` opens one."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = require_directory(root, "a dataset directory", DatasetError)
        self.lock_timeout_s = LOCK_TIMEOUT_S
        path = self.root / MANIFEST
        if path_kind(path) == MISSING:
            raise DatasetError(f"{path}: missing manifest (run dpl repair {self.root} to rebuild it)")
        self.manifest = self._load_manifest(path)

    # --- creation and loading -----------------------------------------------------

    @classmethod
    def create(cls, root: str | os.PathLike[str], task: str, rate_hz: float) -> Dataset:
        """Make an empty dataset directory (refuses one that holds a manifest already)."""
        root = Path(root)
        if (root / MANIFEST).exists():
            raise DatasetError(f"{root}: a dataset exists already")
        if root.exists() and not root.is_dir():
            raise DatasetError(f"{root}: exists and is not a directory")
        (root / EPISODES).mkdir(parents=True, exist_ok=True)
        manifest = {"dpl_dataset": MANIFEST_VERSION, "task": task, "rate_hz": float(rate_hz),
                    "streams": {}, "episodes": []}
        write_json_atomic(root / MANIFEST, manifest)
        return cls(root)

    @staticmethod
    def _load_manifest(path: Path) -> dict[str, Any]:
        """Read and check the whole manifest (manifest_schema) before any of it is used."""
        require_file(path, "the manifest file", DatasetError)
        try:
            manifest = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            why = "nested too deeply" if isinstance(exc, RecursionError) else exc.__class__.__name__
            raise DatasetError(f"{path}: unreadable manifest ({why}); run dpl repair") from exc
        try:
            check_manifest(manifest, MANIFEST_VERSION)
        except SchemaError as exc:
            raise DatasetError(f"{path}: {exc}") from exc
        for entry in manifest["episodes"]:  # by name here (cheap for any size); symlinks when a file is opened
            file = entry["file"]
            if os.path.isabs(file) or not os.path.normpath(file).startswith(EPISODES + os.sep):
                raise DatasetError(f"{path}: episode path {file!r} leaves the dataset directory")
        return manifest

    # --- paths --------------------------------------------------------------------

    @property
    def task(self) -> str:
        return str(self.manifest["task"])

    @property
    def rate_hz(self) -> float:
        return float(self.manifest["rate_hz"])

    @property
    def episodes(self) -> list[dict[str, Any]]:
        return list(self.manifest["episodes"])

    def episode_path(self, entry: Mapping[str, Any] | str) -> Path:
        """The file of a manifest entry, refused if it points outside the dataset (untrusted input)."""
        return _inside_episodes(self.root, entry if isinstance(entry, str) else entry["file"])

    def open_episode(self, entry: Mapping[str, Any] | str | int) -> Episode:
        if isinstance(entry, int):
            entry = self.manifest["episodes"][entry]
        return read_episode(self.episode_path(entry))

    def iter_episodes(self, split: str | None = None) -> Iterator[Episode]:
        for entry in self.manifest["episodes"]:
            if split is None or entry.get("split") == split:
                with self.open_episode(entry) as episode:
                    yield episode

    def partials(self) -> list[Path]:
        return sorted((self.root / EPISODES).glob(".*.h5.partial"))

    def next_index(self) -> int:
        """One past the highest episode number on disk (finished, partial or being salvaged)."""
        return next_episode_index(self.root / EPISODES)

    # --- writing ------------------------------------------------------------------

    def lock(self) -> AbstractContextManager[None]:
        """Exclusive lock on the dataset, waited for up to `lock_timeout_s` [s] (see dataset_lock)."""
        return hold_lock(self.root, LOCK, self.lock_timeout_s)

    def new_episode(self, attrs: Mapping[str, Any], **writer_options: Any) -> EpisodeWriter:
        """A writer for the next episode; finishing it adds it to the manifest."""
        attrs = {"task": self.task, "rate_hz": self.rate_hz, **attrs}
        with self.lock():  # picking the number and creating its .partial is one step for two recorders
            path = self.root / EPISODES / episode_filename(self.next_index())
            return EpisodeWriter(path, attrs, on_finish=self.add_episode, check_before_commit=self.check_fits,
                                 **writer_options)

    def check_fits(self, path: str | os.PathLike[str]) -> None:
        """Refuse an episode file whose task, rate or streams differ from the dataset's (DatasetError).

        Writers call it before their rename, so a mismatch is refused while the
        episode is still a `.partial`; add_episode checks again under the lock.
        """
        self.manifest = self._load_manifest(self.root / MANIFEST)
        with read_episode(path) as episode:
            self._check_matches(episode)

    def add_episode(self, path: str | os.PathLike[str], split: str = "train") -> dict[str, Any]:
        """Enter a finished episode file into the manifest (it must lie in `episodes/`)."""
        return self.add_episodes([path], [split])[0]

    def add_episodes(self, paths: list[str | os.PathLike[str]], splits: list[str]) -> list[dict[str, Any]]:
        """Enter several finished episodes, in order, with one manifest write (what bulk writers use)."""
        files = [f"{EPISODES}/{Path(path).name}" for path in paths]
        for file in files:
            self.episode_path(file)
        with self.lock():
            self.manifest = self._load_manifest(self.root / MANIFEST)
            entries = []
            for file, split in zip(files, splits, strict=True):
                with read_episode(self.root / file) as episode:
                    self._check_matches(episode)
                    entries.append(_entry_for(episode, file, split))
                    if not self.manifest["streams"]:
                        self.manifest["streams"] = _streams_of(episode)
            self.manifest["episodes"] = [e for e in self.manifest["episodes"] if e["file"] not in files] + entries
            write_json_atomic(self.root / MANIFEST, self.manifest)
        return entries

    def _check_matches(self, episode: Episode) -> None:
        if episode.attrs["task"] != self.task:
            raise DatasetError(f"{episode.path}: task {episode.attrs['task']!r}, dataset holds {self.task!r}")
        if abs(episode.attrs["rate_hz"] - self.rate_hz) > 1e-9:
            raise DatasetError(f"{episode.path}: rate {episode.attrs['rate_hz']} Hz, dataset is {self.rate_hz} Hz")
        expected = self.manifest.get("streams") or {}
        if expected:
            found = _streams_of(episode)
            difference = stream_difference(expected, found)
            if difference:
                raise DatasetError(f"{episode.path}: streams differ from the dataset: {difference}")
            for name, info in expected.items():
                if info["shape"] != found[name]["shape"]:
                    raise DatasetError(f"{episode.path}: {name} has shape {found[name]['shape']}, "
                                       f"dataset has {info['shape']}")

    def update(self, **keys: Any) -> None:
        """Set top-level manifest keys that later steps add (`stereo`, `normalization`)."""
        reserved = {"dpl_dataset", "episodes", "streams"}
        if reserved & set(keys):
            raise DatasetError(f"cannot set {sorted(reserved & set(keys))} directly")
        with self.lock():
            self.manifest = self._load_manifest(self.root / MANIFEST)
            self.manifest.update(keys)
            write_json_atomic(self.root / MANIFEST, self.manifest)

    def assign_splits(self, valid: float = 0.1, test: float = 0.0, seed: int = 0) -> dict[str, int]:
        """Split episodes into train/valid/test, stratified by position, reproducibly from `seed`."""
        if valid < 0 or test < 0 or valid + test >= 1:
            raise DatasetError(f"split fractions must be >= 0 and leave some training data: valid={valid} test={test}")
        with self.lock():
            self.manifest = self._load_manifest(self.root / MANIFEST)
            rng = np.random.default_rng(seed)
            groups: dict[str, list[dict[str, Any]]] = {}
            for entry in self.manifest["episodes"]:
                groups.setdefault(str(entry.get("position", "")), []).append(entry)
            for _, entries in sorted(groups.items()):
                order = rng.permutation(len(entries))
                n_test = int(round(test * len(entries)))
                n_valid = int(round(valid * len(entries)))
                for rank, i in enumerate(order):
                    entries[i]["split"] = "test" if rank < n_test else "valid" if rank < n_test + n_valid else "train"
            write_json_atomic(self.root / MANIFEST, self.manifest)
        counts = {s: 0 for s in SPLITS}
        for entry in self.manifest["episodes"]:
            counts[entry["split"]] += 1
        return counts

    # --- rebuilding ---------------------------------------------------------------

    @staticmethod
    def check_rebuildable(root: str | os.PathLike[str]) -> list[Path]:
        """The episode files a rebuild would enter, after the checks that need no HDF5: a dataset directory,
        a manifest that is a file or absent, episodes that are regular files inside `episodes/`."""
        root = require_directory(root, "a dataset directory", DatasetError)
        if path_kind(root / EPISODES) != DIRECTORY:
            raise DatasetError(f"{root}: no {EPISODES}/ directory; not a dataset")
        if path_kind(root / MANIFEST) == DIRECTORY:
            raise DatasetError(f"{root / MANIFEST}: is a directory, expected the manifest file; move it away")
        files = sorted(p for p in (root / EPISODES).glob("episode_*.h5") if EPISODE_NAME.match(p.name))
        for path in files:
            _inside_episodes(root, f"{EPISODES}/{path.name}")
            require_file(path, "an episode file", DatasetError)
        return files

    @classmethod
    def rebuild(cls, root: str | os.PathLike[str], task: str | None = None, rate_hz: float | None = None) -> Dataset:
        """Make the manifest anew from the episode files, keeping splits and added keys where readable.

        task and rate come from the episodes, else from the old manifest (even one that
        fails the schema, if those two fields are sound); with neither, rebuild refuses.
        """
        root = Path(root)
        files = cls.check_rebuildable(root)
        manifest_kind = path_kind(root / MANIFEST)
        old: dict[str, Any] = {}
        if manifest_kind == FILE:
            try:
                old = cls._load_manifest(root / MANIFEST)
            except DatasetError:
                old = {}
        splits = {e["file"]: e.get("split", "train") for e in old.get("episodes", [])}
        entries, streams, first_attrs = [], {}, {}
        for path in files:
            file = f"{EPISODES}/{path.name}"
            with read_episode(path) as episode:
                if not first_attrs:
                    first_attrs, streams = dict(episode.attrs), _streams_of(episode)
                else:
                    difference = stream_difference(streams, episode.streams)
                    if difference:
                        raise DatasetError(f"{path}: streams differ from {files[0].name}: {difference}")
                entries.append(_entry_for(episode, file, splits.get(file, "train")))
        fallback_task, fallback_rate = _task_and_rate(root / MANIFEST) if manifest_kind == FILE else (None, None)
        task = task or first_attrs.get("task") or fallback_task
        rate_hz = rate_hz or first_attrs.get("rate_hz") or fallback_rate
        if task is None or rate_hz is None:
            raise DatasetError(f"{root}: no episodes and no readable manifest to take the task and rate from")
        manifest = {k: v for k, v in old.items() if k not in ("episodes", "streams")}
        manifest.update({"dpl_dataset": MANIFEST_VERSION, "task": task, "rate_hz": float(rate_hz),
                         "streams": streams, "episodes": entries})
        dataset = cls.__new__(cls)
        dataset.root, dataset.manifest, dataset.lock_timeout_s = root, manifest, LOCK_TIMEOUT_S
        with dataset.lock():
            write_json_atomic(root / MANIFEST, manifest)
        return dataset


def _task_and_rate(path: Path) -> tuple[str | None, float | None]:
    """The task and rate of a manifest that may fail the schema elsewhere: each None where unsound."""
    try:
        raw = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None, None
    if not isinstance(raw, dict):
        return None, None
    task = raw.get("task") if isinstance(raw.get("task"), str) else None
    rate = raw.get("rate_hz")
    rate = float(rate) if positive_number(rate) is None else None
    return task, rate


def open_dataset(root: str | os.PathLike[str]) -> Dataset:
    """Open a dataset, turning an unexpected OS error into a one-line DplError."""
    try:
        return Dataset(root)
    except DplError:
        raise
    except OSError as exc:
        raise DatasetError(f"{root}: {exc.strerror or exc}") from exc
