"""A dataset directory: `episodes/*.h5` plus the manifest `dataset.json`.

The manifest is derived data: every field of an episode entry is read from the
episode file, so `rebuild()` (what `dpl repair` runs) can always make it anew.
It is written atomically (temp file + fsync + rename) under an exclusive lock
on `DATASET/.lock`, so two writers never interleave and a killed one leaves
either the old manifest or the new one. Keys that later steps add (`stereo`,
`normalization`, ...) survive a rebuild.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from dpl_data.episode_reader import Episode, read_episode
from dpl_data.episode_writer import EpisodeWriter, fsync_path
from dpl_data.errors import DatasetError, DplError
from dpl_data.schema import stream_difference

MANIFEST = "dataset.json"
LOCK = ".lock"
EPISODES = "episodes"
MANIFEST_VERSION = 1
SPLITS = ("train", "valid", "test")
EPISODE_NAME = re.compile(r"^episode_(\d{6,})\.h5$")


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
        self.root = Path(root)
        path = self.root / MANIFEST
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: no such dataset directory")
        if not path.is_file():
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
        try:
            manifest = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DatasetError(f"{path}: unreadable manifest ({exc.__class__.__name__}); run dpl repair") from exc
        if not isinstance(manifest, dict) or manifest.get("dpl_dataset") != MANIFEST_VERSION:
            raise DatasetError(f"{path}: not a dpl manifest (dpl_dataset != {MANIFEST_VERSION})")
        episodes = manifest.get("episodes")
        if not isinstance(episodes, list):
            raise DatasetError(f"{path}: 'episodes' must be a list")
        for entry in episodes:
            if not isinstance(entry, dict) or not isinstance(entry.get("file"), str):
                raise DatasetError(f"{path}: every episode entry needs a 'file'")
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
        file = entry if isinstance(entry, str) else entry["file"]
        path = (self.root / file).resolve()
        if not path.is_relative_to((self.root / EPISODES).resolve()):
            raise DatasetError(f"{self.root / MANIFEST}: episode path {file!r} leaves the dataset directory")
        return path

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

    @contextmanager
    def lock(self) -> Iterator[None]:
        """Exclusive lock on the dataset; refused at once (not waited for) if another writer holds it."""
        handle = open(self.root / LOCK, "a")
        try:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError as exc:
                raise DatasetError(f"{self.root}: another process is writing this dataset ({LOCK} is held)") from exc
            yield
        finally:
            handle.close()

    def new_episode(self, attrs: Mapping[str, Any], **writer_options: Any) -> EpisodeWriter:
        """A writer for the next episode; finishing it adds it to the manifest."""
        attrs = {"task": self.task, "rate_hz": self.rate_hz, **attrs}
        with self.lock():  # picking the number and creating its .partial is one step for two recorders
            path = self.root / EPISODES / episode_filename(self.next_index())
            return EpisodeWriter(path, attrs, on_finish=self.add_episode, **writer_options)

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

    @classmethod
    def rebuild(cls, root: str | os.PathLike[str], task: str | None = None, rate_hz: float | None = None) -> Dataset:
        """Make the manifest anew from the episode files, keeping splits and added keys where readable."""
        root = Path(root)
        if not (root / EPISODES).is_dir():
            raise DatasetError(f"{root}: no {EPISODES}/ directory; not a dataset")
        old: dict[str, Any] = {}
        if (root / MANIFEST).is_file():
            try:
                old = cls._load_manifest(root / MANIFEST)
            except DatasetError:
                old = {}
        splits = {e["file"]: e.get("split", "train") for e in old.get("episodes", [])}
        files = sorted(p for p in (root / EPISODES).glob("episode_*.h5") if EPISODE_NAME.match(p.name))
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
        manifest = {k: v for k, v in old.items() if k not in ("episodes", "streams")}
        manifest.update({
            "dpl_dataset": MANIFEST_VERSION,
            "task": task or first_attrs.get("task") or old.get("task", ""),
            "rate_hz": float(rate_hz or first_attrs.get("rate_hz") or old.get("rate_hz", 0.0)),
            "streams": streams,
            "episodes": entries,
        })
        (root / LOCK).touch()
        dataset = cls.__new__(cls)
        dataset.root, dataset.manifest = root, manifest
        with dataset.lock():
            write_json_atomic(root / MANIFEST, manifest)
        return dataset


def open_dataset(root: str | os.PathLike[str]) -> Dataset:
    """Open a dataset, turning an unexpected OS error into a one-line DplError."""
    try:
        return Dataset(root)
    except DplError:
        raise
    except OSError as exc:
        raise DatasetError(f"{root}: {exc.strerror or exc}") from exc
