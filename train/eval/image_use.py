"""Does a qdm run read its camera? Its teacher-forced pose error with each demonstration's own frames and
with another demonstration's frames.

Fed the true pose in training, a model can predict the next pose from the pose
history alone and never learn to look (the copycat shortcut; docs/results/qdm).
Such a model does the same whatever it sees: swapping the frames of two
demonstrations moves its encoder's attention points but not its poses. Measured over
the first `steps` inputs, where every demonstration starts from the same pose and
only the image tells where the cups are.

    python -m train.eval.image_use RUN --data DIR [--steps 15] [--weights best|last|ema] [--onset 8] [--free]
                                   [--also DIR] [--picture FILE]

`--onset N` adds a second table: the y (m, the axis the stack's positions lie
along) that the model predicts for t+T at each of the first N steps, beside the
recorded one, for every pair. A model that ignores the camera predicts the same
onset for every frames column; one that ignores the pose, for every poses row.
`--also DIR` adds each episode of DIR (untrained positions, such as B and D)
with its own poses and frames: does the model follow B's recorded onset, or
snap onto a trained one? `--picture FILE` draws the encoder's points on the
first frame of every training episode and of every `--also` episode: do the
points follow the cups from position to position? `--free` feeds the model its
own predicted pose of t+T as the next input instead of the recorded one (only
the first pose is recorded), with the recorded frames: does a drift in closed
loop come from the pose it is fed back, or already from what it sees?
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np
import torch
import typer

from dpl_data.dataset import open_dataset
from dpl_data.errors import DplError
from train.errors import TrainError
from train.models.qdm import QDMRNN
from train.models.qdm_spec import pose_of
from train.policy import load_policy


@dataclass(frozen=True)
class ImageUse:
    """One pair: `poses_of`'s poses with `frames_of`'s frames. pose_error: mean |predicted - true| of the
    poses t+1..t+T over the first steps (normalized units); points_moved: mean |points - points with the
    demonstration's own frames| (normalized image units)."""

    poses_of: str
    frames_of: str
    pose_error: float
    points_moved: float
    predicted_y: tuple[float, ...] = ()  # m, the pose of t+T at each step
    recorded_y: tuple[float, ...] = ()


def _qdm_network(run: Path, weights: str) -> QDMRNN:
    network = getattr(load_policy(run, weights), "network", None)
    if not isinstance(network, QDMRNN):
        raise TrainError(f"{run}: image_use measures qdm runs only")
    return network


def _images(frames: np.ndarray) -> torch.Tensor:
    """uint8 frames (N, H, W, 3) -> (N, 3, H, W) in [0, 1], as the encoder takes them."""
    return torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float() / 255.0


def _rollout(network: QDMRNN, frames: np.ndarray, poses: np.ndarray, steps: int,
             free: bool = False) -> tuple[float, np.ndarray, tuple[float, ...]]:
    """Teacher-forced steps (`free`: fed its own poses after the first): (mean pose error, points (steps, K, 2),
    predicted y of t+T at each step [m])."""
    horizon, low, span = network.config.horizon, network.pose_low, network.pose_high - network.pose_low
    images = _images(frames[: steps * horizon: horizon])
    state, errors, predicted_y = network.initial_state(1), [], []
    pose = (torch.from_numpy(poses[0]) - low) / span
    with torch.no_grad():
        for s in range(steps):
            if not free:
                pose = (torch.from_numpy(poses[s * horizon]) - low) / span
            predicted, _, state = network.step(images[s: s + 1], pose[None], state)
            pose = predicted[0, -1]  # t+T: the next input's time
            truth = (torch.from_numpy(poses[s * horizon + 1: (s + 1) * horizon + 1]) - low) / span
            errors.append(float((predicted[0] - truth).abs().mean()))
            predicted_y.append(float(predicted[0, -1, 0] * span[0] + low[0]))
        points = network.encoder(images).numpy()  # what it sees, in one call (step decodes the points at t+T)
    return float(np.mean(errors)), points, tuple(predicted_y)


def _episodes(data: Path, camera: str, split: str | None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """name (the position) -> (frames, poses) of `data`'s episodes of `split` (None: all)."""
    dataset = open_dataset(data)
    episodes = {}
    for entry in dataset.episodes:
        if split is not None and entry.get("split", "train") != split:
            continue
        with dataset.open_episode(entry) as episode:
            poses = pose_of(episode["obs/ee_pos"][()], episode["obs/gripper"][()])
            episodes[str(entry.get("position", entry["file"]))] = (np.asarray(episode.frames(camera)[()]), poses)
    return episodes


def image_use(run: Path, data: Path, steps: int = 15, weights: str = "best",
              also: tuple[Path, ...] = (), free: bool = False) -> list[ImageUse]:
    """Every (poses, frames) pair of `data`'s training episodes, own frames first for each, then each episode
    of the `also` datasets (untrained positions) with its own frames only; `weights` "last" measures
    checkpoint.pt instead of best.pt; `free` feeds each rollout its own poses after the first."""
    network = _qdm_network(run, weights)
    horizon = network.config.horizon
    episodes = _episodes(data, network.config.camera, "train")
    untrained = [(name, episode) for root in also for name, episode in _episodes(root, network.config.camera,
                                                                                  None).items()]
    shortest = min(len(poses) for _, (_, poses) in [*episodes.items(), *untrained])
    steps = min(steps, (shortest - 1) // horizon)
    if len(episodes) < 2 or steps < 1:
        raise TrainError(f"{data}: image_use needs two training episodes of at least {horizon + 1} frames")
    rows = []
    for k, (name, (own_frames, poses)) in enumerate([*episodes.items(), *untrained]):
        recorded = tuple(float(poses[(s + 1) * horizon, 0]) for s in range(steps))
        error, own_points, predicted = _rollout(network, own_frames, poses, steps, free)  # the own row, run once
        rows.append(ImageUse(name, name, error, 0.0, predicted, recorded))
        others = [o for o in episodes if o != name] if k < len(episodes) else []  # untrained: own frames only
        for other in others:
            error, points, predicted = _rollout(network, episodes[other][0], poses, steps, free)
            rows.append(ImageUse(name, other, error, float(np.abs(points - own_points).mean()), predicted, recorded))
    return rows


def first_frame_points(run: Path, datasets: list[Path], out: Path, weights: str = "best") -> Path:
    """The encoder's points on the first frame of every episode of `datasets` (the first: its training split)."""
    from train.eval.pictures import points_strip

    network = _qdm_network(run, weights)
    shots = []
    for number, root in enumerate(datasets):
        dataset = open_dataset(root)
        for entry in dataset.episodes:
            if number == 0 and entry.get("split", "train") != "train":
                continue
            with dataset.open_episode(entry) as episode:
                frame = np.asarray(episode.frames(network.config.camera)[0])
            with torch.no_grad():
                points = network.encoder(_images(frame[None])).reshape(-1, 2).numpy()
            trained = "trained" if number == 0 else "untrained"
            shots.append((f"{entry.get('position', entry['file'])} ({trained})", frame, points))
    shots.sort(key=lambda shot: shot[0])
    return points_strip(shots, f"encoder points on the first frame, {run.name}", out)


def main(run: Annotated[Path, typer.Argument(help="a qdm run directory")],
         data: Annotated[Path, typer.Option("--data", help="the dataset it was trained on")],
         steps: Annotated[int, typer.Option("--steps", help="teacher-forced inputs from the start")] = 15,
         weights: Annotated[str, typer.Option("--weights",
                                              help="best (best.pt) | last (checkpoint.pt) | ema (ema.pt)")] = "best",
         onset: Annotated[int, typer.Option("--onset", help="also print the predicted y of the first N steps "
                                                           "(at most --steps)")] = 0,
         picture: Annotated[Path | None, typer.Option("--picture", help="PNG: points on every first frame")] = None,
         also: Annotated[list[Path] | None, typer.Option("--also", help="datasets of untrained positions: "
                                                           "their own rows, and their frames in --picture")] = None,
         free: Annotated[bool, typer.Option("--free", help="feed the model its own predicted poses after the "
                                                           "first, with the recorded frames")] = False,
         ) -> None:
    """Print the pose error and the points' movement with own and swapped frames."""
    try:
        rows = image_use(run, data, steps, weights, tuple(also or ()), free)
        if picture is not None:
            first_frame_points(run, [data, *(also or [])], picture, weights)
    except DplError as error:  # a bad run or dataset: one line, no traceback
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(2) from None
    typer.echo("| poses of | frames of | pose error | points moved |\n|---|---|---|---|")
    for row in rows:
        typer.echo(f"| {row.poses_of} | {row.frames_of} | {row.pose_error:.4f} | {row.points_moved:.4f} |")
    if onset > 0:
        typer.echo("\n" + onset_table(rows, onset))


def onset_table(rows: list[ImageUse], steps: int) -> str:
    """Markdown: per pair, the predicted y [m] of t+T at each of the first `steps` steps, after each poses
    row's recorded y."""
    steps = min(steps, len(rows[0].predicted_y))
    lines = ["| poses of | frames of | " + " | ".join(f"step {s}" for s in range(steps)) + " |",
             "|---" * (steps + 2) + "|"]
    for row in rows:
        if row.frames_of == row.poses_of:
            lines.append(f"| {row.poses_of} | (recorded) | " + " | ".join(f"{y:.3f}" for y in row.recorded_y[:steps])
                         + " |")
        lines.append(f"| {row.poses_of} | {row.frames_of} | "
                     + " | ".join(f"{y:.3f}" for y in row.predicted_y[:steps]) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    typer.run(main)
