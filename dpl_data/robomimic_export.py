"""Episodes as one robomimic HDF5 file, laid out the way robomimic's own loaders read it.

What robomimic reads (robomimic/utils/dataset.py SequenceDataset, utils/file_utils.py):
`data/demo_N/obs/<key>` and, by default (`hdf5_load_next_obs`), `next_obs/<key>`;
`data/demo_N/{actions,rewards,dones}`; `data/demo_N.attrs["num_samples"]`;
`data.attrs["env_args"]` (JSON: env_name, type, env_kwargs) and `data.attrs["total"]`;
`mask/<split>` (demo names as bytes) for `filter_by_attribute`. Demos are sorted by
the number after "demo_", so they are numbered 0.. in the order given.

Observation keys are flat names (robomimic looks keys up in one dict per
modality): obs/joints -> "joints", obs/human/palm -> "human_palm", camera
"left" -> "left_image" as (T, H, W, 3) uint8. Actions are one (T, D) array: by
default the arm command (action/joints if recorded, else action/ee_pos)
followed by action/gripper; the streams used and their per-dimension names are
kept in `data.attrs["dpl_action_streams"]` and `["dpl_action_names"]` (JSON).

Our scenes are not robosuite or gym environments; `env_args["type"]` is
robomimic's GYM_TYPE (2), the generic "make by name with kwargs" kind, so the
file loads for training; rollouts through robomimic's env factory are not supported.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from dpl_data.episode_reader import Episode, read_episode
from dpl_data.episode_writer import HDF5_LIBVER_NO_SWMR, fsync_path
from dpl_data.errors import ConversionError
from dpl_data.schema import camera_of, is_image

ROBOMIMIC_GYM_TYPE = 2  # robomimic.envs.env_base.EnvType.GYM_TYPE
OBS_KEYS = {
    "obs/joints": "joints",
    "obs/gripper": "gripper",
    "obs/ee_pos": "ee_pos",
    "obs/human/palm": "human_palm",
    "obs/human/elbow": "human_elbow",
}
ARM_ACTIONS = ("action/joints", "action/ee_pos")  # the first one present is the default arm command
GRIPPER_ACTION = "action/gripper"
IMAGE_BLOCK_FRAMES = 64  # frames copied at once: bounds memory for long image streams
IMAGE_COMPRESSION = "gzip"  # what robomimic's own dataset scripts use; readable everywhere


@dataclass(frozen=True)
class RobomimicExport:
    """What was written: the file, demos, samples, the action layout, and streams left out."""

    path: Path
    demos: int
    total: int
    action_streams: tuple[str, ...]
    skipped_streams: tuple[str, ...]


def obs_key(stream: str) -> str:
    """The robomimic observation key of a dpl stream ('left_image' for obs/images/left)."""
    if is_image(stream):
        return f"{camera_of(stream)}_image"
    return OBS_KEYS[stream]


def default_action_streams(streams: Iterable[str]) -> list[str]:
    """Arm command (action/joints, else action/ee_pos), then action/gripper, as far as recorded."""
    streams = set(streams)
    chosen = [next((s for s in ARM_ACTIONS if s in streams), None)]
    chosen.append(GRIPPER_ACTION if GRIPPER_ACTION in streams else None)
    return [s for s in chosen if s is not None]


def _layout(episode: Episode) -> dict[str, tuple[int, ...]]:
    return {name: info.shape for name, info in episode.streams.items()}


def _env_args(first: Episode) -> str:
    attrs = first.attrs
    try:
        scene: Any = json.loads(attrs["scene"])
    except json.JSONDecodeError:
        scene = attrs["scene"]
    cameras = {cam: {k: v for k, v in first.stream_attrs(f"obs/images/{cam}").items() if k not in ("names", "unit")}
               for cam in first.cameras}
    kwargs = {"rate_hz": attrs["rate_hz"], "scene": scene, "camera_names": first.cameras, "cameras": cameras}
    return json.dumps({"env_name": attrs["task"], "type": ROBOMIMIC_GYM_TYPE, "env_kwargs": kwargs})


def _next(values: np.ndarray) -> np.ndarray:
    """next_obs as robomimic stores it: frame t+1, the last frame repeated at the end."""
    return np.concatenate([values[1:], values[-1:]], axis=0)


def _write_images(group: h5py.Group, next_group: h5py.Group | None, key: str, frames: h5py.Dataset) -> None:
    length, shape = frames.shape[0], frames.shape[1:]
    options = {"shape": (length, *shape), "dtype": np.uint8, "chunks": (1, *shape), "compression": IMAGE_COMPRESSION}
    obs = group.create_dataset(key, **options)
    nxt = next_group.create_dataset(key, **options) if next_group is not None else None
    for start in range(0, length, IMAGE_BLOCK_FRAMES):
        stop = min(start + IMAGE_BLOCK_FRAMES, length)
        block = frames[start:min(stop + 1, length)]  # one frame of look-ahead for next_obs
        obs[start:stop] = block[: stop - start]
        if nxt is not None:
            shifted = block[1:] if len(block) > stop - start else np.concatenate([block[1:], block[-1:]])
            nxt[start:stop] = shifted


def _write_demo(data: h5py.Group, demo: str, episode: Episode, actions: Sequence[str], next_obs: bool) -> int:
    group = data.create_group(demo)
    obs = group.create_group("obs")
    nxt = group.create_group("next_obs") if next_obs else None
    for stream in sorted(episode.streams):
        if stream in OBS_KEYS:
            values = episode[stream]
            obs.create_dataset(obs_key(stream), data=values)
            if nxt is not None:
                nxt.create_dataset(obs_key(stream), data=_next(values))
        elif is_image(stream):
            _write_images(obs, nxt, obs_key(stream), episode.frames(camera_of(stream)))
    length = episode.length
    group.create_dataset("actions", data=np.concatenate([episode[s] for s in actions], axis=1))
    group.create_dataset("rewards", data=np.zeros(length, dtype=np.float64))
    dones = np.zeros(length, dtype=np.int64)
    dones[-1] = 1
    group.create_dataset("dones", data=dones)
    group.attrs["num_samples"] = length
    group.attrs["dpl_episode"] = episode.path.name
    group.attrs["dpl_success"] = bool(episode.attrs["success"])
    group.attrs["dpl_position"] = episode.attrs["position"]
    return length


def _check_same_layout(episode: Episode, expected: dict[str, tuple[int, ...]], first: Path) -> None:
    found = _layout(episode)
    if found != expected:
        differ = sorted(set(found) ^ set(expected)) or sorted(n for n in found if found[n] != expected[n])
        raise ConversionError(f"{episode.path}: streams differ from {first.name} ({', '.join(differ)}); "
                              "robomimic needs the same keys and shapes in every demo")


def export_robomimic(
    episodes: Sequence[tuple[str | os.PathLike[str], str | None]],
    out: str | os.PathLike[str],
    *,
    action_streams: Sequence[str] | None = None,
    next_obs: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> RobomimicExport:
    """Write (episode file, split) pairs as the robomimic file `out`; demo_N is the N-th pair.

    action_streams: the streams concatenated into `actions`, in order (default:
    `default_action_streams`). next_obs: also write `next_obs` (robomimic's
    loaders read it unless told `hdf5_load_next_obs=False`; it doubles the size).
    A split of None counts as "train". The file appears only when complete; an
    existing non-empty `out` is refused.
    """
    out = Path(out)
    if not episodes:
        raise ConversionError(f"{out}: no episodes to export")
    if out.exists() and (out.is_dir() or out.stat().st_size > 0):
        raise ConversionError(f"{out}: exists already; choose a new file")
    if not out.parent.is_dir():
        raise ConversionError(f"{out.parent}: no such directory")
    partial = out.with_name("." + out.name + ".partial")
    try:
        handle = h5py.File(partial, "w-", libver=HDF5_LIBVER_NO_SWMR)
    except (OSError, FileExistsError) as exc:
        raise ConversionError(f"{partial}: cannot create (another export running?)") from exc
    try:
        result = _write_file(handle, episodes, out, action_streams, next_obs, progress)
        handle.close()
        fsync_path(partial)
        os.replace(partial, out)
    finally:
        handle.close()
        partial.unlink(missing_ok=True)
    return result


def _write_file(handle: h5py.File, episodes: Sequence[tuple[str | os.PathLike[str], str | None]], out: Path,
                action_streams: Sequence[str] | None, next_obs: bool,
                progress: Callable[[int, int], None] | None) -> RobomimicExport:
    data = handle.create_group("data")
    masks: dict[str, list[str]] = {"train": [], "valid": []}
    total, layout, first_path = 0, None, None
    actions: list[str] = []
    skipped: list[str] = []
    for index, (path, split) in enumerate(episodes):
        with read_episode(path) as episode:
            if layout is None:
                layout, first_path = _layout(episode), episode.path
                actions = list(action_streams) if action_streams is not None else \
                    default_action_streams(episode.streams)
                missing = [s for s in actions if s not in episode.streams or not s.startswith("action/")]
                if missing or not actions:
                    recorded = [s for s in sorted(episode.streams) if s.startswith("action/")]
                    raise ConversionError(f"{episode.path}: cannot build actions from {missing or 'nothing'}; "
                                          f"action streams recorded: {', '.join(recorded) or 'none'}")
                skipped = [s for s in sorted(episode.streams) if s != "time" and s not in actions
                           and s not in OBS_KEYS and not is_image(s)]
                data.attrs["env_args"] = _env_args(episode)
                data.attrs["dpl_action_streams"] = json.dumps(actions)
                data.attrs["dpl_action_names"] = json.dumps([n for s in actions for n in episode.streams[s].names])
                data.attrs["dpl_obs_streams"] = json.dumps(
                    {obs_key(s): s for s in sorted(episode.streams) if s in OBS_KEYS or is_image(s)})
            else:
                assert first_path is not None
                _check_same_layout(episode, layout, first_path)
            demo = f"demo_{index}"
            total += _write_demo(data, demo, episode, actions, next_obs)
            masks.setdefault(split or "train", []).append(demo)
        if progress is not None:
            progress(index + 1, len(episodes))
    data.attrs["total"] = total
    for split, demos in masks.items():
        handle.create_dataset(f"mask/{split}", data=np.array(demos, dtype="S"))  # bytes, as robomimic writes
    return RobomimicExport(out, len(episodes), total, tuple(actions), tuple(skipped))
