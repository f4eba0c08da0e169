"""`dpl convert`: one entry point from any source we read to any format we write.

Sources: a dataset directory (HDF5 episodes + dataset.json), one episode .h5,
one .mcap, or a directory of .mcap files. Targets: "hdf5" (a dataset
directory), "mcap" (a directory with one .mcap per episode), "robomimic" (one
HDF5 file). Why one function: the CLI stays a thin parser, and the rules every
conversion shares live here once: the source is never modified, an existing
non-empty destination is refused, and the output is built under a hidden
temporary name beside the destination and renamed into place only when
complete, so a bad input or a crash leaves no half-written destination behind.
"""

from __future__ import annotations

import os
import secrets
import shutil
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from dpl_data.dataset import EPISODE_NAME, EPISODES, MANIFEST, Dataset, episode_filename, open_dataset
from dpl_data.episode_reader import read_episode
from dpl_data.episode_writer import EpisodeWriter
from dpl_data.errors import ConversionError, SchemaError
from dpl_data.input_paths import DIRECTORY, FILE, MISSING, path_kind, require_new_output
from dpl_data.mcap_export import check_jpeg_quality, write_episode_mcap
from dpl_data.mcap_import import McapInfo, import_mcap_episode, read_mcap_info
from dpl_data.robomimic_export import export_robomimic
from dpl_data.schema import camera_of, is_image

FORMATS = ("hdf5", "mcap", "robomimic")
HDF5_SUFFIXES = (".h5", ".hdf5")
MCAP_SUFFIX = ".mcap"
_MANIFEST_OWN_KEYS = ("dpl_dataset", "task", "rate_hz", "streams", "episodes")

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class ConversionReport:
    """What a conversion wrote and what it left out.

    files: the files written (episode files, .mcap files, or the robomimic file).
    skipped_topics: MCAP input only: topic -> messages skipped, over all files.
    skipped_streams: robomimic output only: streams that are neither obs nor actions there.
    """

    src: Path
    to: str
    out: Path
    episodes: int
    frames: int
    files: tuple[Path, ...]
    skipped_topics: dict[str, int] = field(default_factory=dict)
    skipped_streams: tuple[str, ...] = ()

    def lines(self) -> list[str]:
        """What the CLI prints: one summary line, then one per skipped topic or stream."""
        lines = [f"{self.src} -> {self.out} ({self.to}): {self.episodes} episodes, {self.frames} frames, "
                 f"{len(self.files)} files"]
        lines += [f"skipped unknown topic {topic} ({count} messages)" for topic, count in self.skipped_topics.items()]
        lines += [f"left out stream {name} (neither obs nor action in robomimic)" for name in self.skipped_streams]
        return lines


@dataclass(frozen=True)
class _Source:
    kind: str  # "hdf5" or "mcap"
    items: list[tuple[Path, str | None]]  # (file, split); split None for a lone file
    dataset: Dataset | None = None


def _find_source(src: Path) -> _Source:
    kind = path_kind(src)
    if kind == MISSING:
        raise ConversionError(f"{src}: no such file or directory")
    if kind == DIRECTORY:
        if path_kind(src / MANIFEST) != MISSING:
            dataset = open_dataset(src)
            items = [(dataset.episode_path(e), str(e.get("split", "train"))) for e in dataset.episodes]
            if not items:
                raise ConversionError(f"{src}: the dataset holds no episodes")
            return _Source("hdf5", items, dataset)
        mcaps = sorted(p for p in src.glob("*" + MCAP_SUFFIX) if p.is_file() and not p.name.startswith("."))
        if not mcaps:
            raise ConversionError(f"{src}: neither a dataset (no {MANIFEST}) nor a directory of .mcap files")
        return _Source("mcap", [(p, None) for p in mcaps])
    suffix = src.suffix.lower()
    if suffix in HDF5_SUFFIXES:
        return _Source("hdf5", [(src, None)])
    if suffix == MCAP_SUFFIX:
        return _Source("mcap", [(src, None)])
    raise ConversionError(f"{src}: unknown file type {suffix or '(none)'!r}; "
                          "expected a dataset directory, an episode .h5, a .mcap or a directory of .mcap files")


def _check_destination(out: Path, src: Path) -> None:
    require_new_output(out, ConversionError)
    kind = path_kind(out)
    where = out.parent.resolve() / out.name
    if where.is_relative_to(src.resolve()):
        raise ConversionError(f"{out}: lies inside the source {src}; choose a destination outside it")
    if kind == DIRECTORY and any(out.iterdir()):
        raise ConversionError(f"{out}: exists and is not empty; choose a new destination")
    if kind == FILE and out.stat().st_size > 0:
        raise ConversionError(f"{out}: exists already; choose a new destination")
    if path_kind(out.parent) != DIRECTORY:
        raise ConversionError(f"{out.parent}: no such directory")


def _hidden_dir_beside(out: Path) -> Path:
    """A new hidden directory next to `out`, with the mode the umask gives (mkdtemp would make it 0700,
    and the staging directory becomes the output)."""
    for _ in range(100):
        path = out.parent / f".{out.name}.{secrets.token_hex(4)}.tmp"
        try:
            path.mkdir(mode=0o777)
            return path
        except FileExistsError:
            continue
        except OSError as exc:
            raise ConversionError(f"{out.parent}: cannot write the output there ({exc.strerror or exc})") from exc
    raise ConversionError(f"{out.parent}: cannot find a free temporary name")


@contextmanager
def _staging_dir(out: Path) -> Iterator[Path]:
    """A hidden directory beside `out` that becomes `out` on success and vanishes on failure."""
    if out.exists() and not out.is_dir():
        raise ConversionError(f"{out}: exists and is a file; the output is a directory")
    staging = _hidden_dir_beside(out)
    try:
        yield staging
        os.replace(staging, out)  # replaces an empty directory; `out` appears complete or not at all
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _tick(progress: Progress | None, done: int, total: int) -> None:
    if progress is not None:
        progress(done, total)


# --- HDF5 -> HDF5 (a lone episode into a dataset, or a copy of a dataset) ----------------------


def _copy_episodes(source: _Source, root: Path, progress: Progress | None) -> list[Path]:
    with read_episode(source.items[0][0]) as first:
        dataset = Dataset.create(root, first.attrs["task"], first.attrs["rate_hz"])
    if source.dataset is not None:
        extras = {k: v for k, v in source.dataset.manifest.items() if k not in _MANIFEST_OWN_KEYS}
        if extras:
            dataset.update(**extras)
    written = []
    for done, (path, split) in enumerate(source.items, start=1):
        with read_episode(path) as episode:
            names = {name: info.names for name, info in episode.streams.items()}
            cameras = {camera_of(n): {k: v for k, v in episode.stream_attrs(n).items() if k not in ("names", "unit")}
                       for n in episode.streams if is_image(n)}
            name = path.stem + ".h5"
            if not EPISODE_NAME.match(name) or (root / EPISODES / name).exists():
                name = episode_filename(dataset.next_index())
            target = root / EPISODES / name
            writer = EpisodeWriter(target, episode.attrs, names=names, camera_info=cameras,
                                   on_finish=lambda p, s=split: dataset.add_episode(p, split=s or "train"),
                                   check_before_commit=dataset.check_fits)
            try:
                try:
                    writer.copy_from({name: info.dataset for name, info in episode.streams.items()},
                                     episode.length)
                except SchemaError as exc:  # NaN or Inf in the source: name the file it came from
                    raise ConversionError(f"{path}: {exc}") from exc
                written.append(writer.finish())
            except BaseException:
                writer.discard()
                raise
        _tick(progress, done, len(source.items))
    return written


# --- MCAP -> HDF5 -------------------------------------------------------------------------------


def _read_infos(source: _Source) -> list[McapInfo]:
    infos = [read_mcap_info(path) for path, _ in source.items]
    first = infos[0]
    for info in infos[1:]:
        if info.attrs["task"] != first.attrs["task"] or abs(info.attrs["rate_hz"] - first.attrs["rate_hz"]) > 1e-9:
            raise ConversionError(f"{info.path}: task {info.attrs['task']!r} at {info.attrs['rate_hz']} Hz, but "
                                  f"{first.path.name} is {first.attrs['task']!r} at {first.attrs['rate_hz']} Hz")
    return infos


def _import_mcaps(source: _Source, root: Path, progress: Progress | None, total: int
                  ) -> tuple[list[Path], dict[str, int]]:
    infos = _read_infos(source)  # every file's metadata is checked before any episode is written
    dataset = Dataset.create(root, infos[0].attrs["task"], infos[0].attrs["rate_hz"])
    written, skipped = [], {}
    for done, info in enumerate(infos, start=1):
        result = import_mcap_episode(info.path, dataset, info=info)
        written.append(result.episode)
        for topic, count in result.skipped_topics.items():
            skipped[topic] = skipped.get(topic, 0) + count
        _tick(progress, done, total)
    return written, skipped


def _frames_of(paths: Sequence[Path]) -> int:
    total = 0
    for path in paths:
        with read_episode(path) as episode:
            total += episode.length
    return total


def _rename_into(paths: Sequence[Path], staging: Path, out: Path) -> tuple[Path, ...]:
    return tuple(out / p.relative_to(staging) for p in paths)


# --- the entry point ----------------------------------------------------------------------------


def convert(
    src: str | os.PathLike[str],
    to: str,
    out: str | os.PathLike[str],
    *,
    jpeg_quality: int | None = None,
    progress: Progress | None = None,
) -> ConversionReport:
    """Convert `src` to format `to` ("hdf5", "mcap" or "robomimic") at the new path `out`.

    jpeg_quality: MCAP output only: store frames as JPEG of this quality (1..100)
    instead of lossless PNG. progress: called as progress(done, total) per episode.
    Raises ConversionError (or another DplError) with one line naming the file.
    """
    if to not in FORMATS:
        raise ConversionError(f"unknown target format {to!r}; choose one of: {', '.join(FORMATS)}")
    if jpeg_quality is not None and to != "mcap":
        raise ConversionError(f"--jpeg-quality applies to --to mcap only, not {to}")
    check_jpeg_quality(jpeg_quality)
    src, out = Path(src), Path(out)
    source = _find_source(src)
    _check_destination(out, src)
    if source.kind == "mcap" and to == "mcap":
        raise ConversionError(f"{src}: is MCAP already; convert it --to hdf5 first")
    count = len(source.items)
    skipped_topics: dict[str, int] = {}
    if to == "mcap":
        with _staging_dir(out) as staging:
            written, frames = [], 0
            for done, (path, split) in enumerate(source.items, start=1):
                with read_episode(path) as episode:
                    target = staging / (path.stem + MCAP_SUFFIX)
                    written.append(write_episode_mcap(episode, target, jpeg_quality=jpeg_quality, split=split))
                    frames += episode.length
                _tick(progress, done, count)
            files = _rename_into(written, staging, out)
        return ConversionReport(src, to, out, count, frames, files)
    if to == "hdf5":
        with _staging_dir(out) as staging:
            if source.kind == "mcap":
                written, skipped_topics = _import_mcaps(source, staging, progress, count)
            else:
                written = _copy_episodes(source, staging, progress)
            frames = _frames_of(written)
            files = _rename_into(written, staging, out)
        return ConversionReport(src, to, out, count, frames, files, skipped_topics)
    # robomimic
    if source.kind == "mcap":
        staging = _hidden_dir_beside(out)
        try:
            written, skipped_topics = _import_mcaps(source, staging, progress, 2 * count)
            dataset = Dataset(staging)
            items = [(dataset.episode_path(e), str(e.get("split", "train"))) for e in dataset.episodes]
            result = export_robomimic(items, out, progress=lambda d, _t: _tick(progress, count + d, 2 * count))
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    else:
        result = export_robomimic(source.items, out, progress=progress)
    return ConversionReport(src, to, out, result.demos, result.total, (out,), skipped_topics, result.skipped_streams)
