"""Does a qdm run read its camera? Its teacher-forced pose error with each demonstration's own frames and
with another demonstration's frames.

Fed the true pose in training, a model can predict the next pose from the pose
history alone and never learn to look (the copycat shortcut; docs/results/qdm).
Such a model does the same whatever it sees: swapping the frames of two
demonstrations moves its encoder's attention points but not its poses. Measured over
the first `steps` inputs, where every demonstration starts from the same pose and
only the image tells where the cups are.

    python -m train.eval.image_use RUN --data DIR [--steps 15] [--weights best|last]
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


def _rollout(network: QDMRNN, frames: np.ndarray, poses: np.ndarray, steps: int) -> tuple[float, np.ndarray]:
    """Teacher-forced steps: (mean pose error, points (steps, K, 2))."""
    horizon, low, span = network.config.horizon, network.pose_low, network.pose_high - network.pose_low
    images = torch.from_numpy(np.ascontiguousarray(frames[: steps * horizon: horizon])).permute(0, 3, 1, 2)
    images = images.float() / 255.0
    state, errors = network.initial_state(1), []
    for s in range(steps):
        pose = (torch.from_numpy(poses[s * horizon]) - low) / span
        predicted, _, state = network.step(images[s: s + 1], pose[None], state)
        truth = (torch.from_numpy(poses[s * horizon + 1: (s + 1) * horizon + 1]) - low) / span
        errors.append(float((predicted[0] - truth).abs().mean()))
    with torch.no_grad():  # what it sees, in one call (step returns the decoded points at t+T)
        points = network.encoder(images).numpy()
    return float(np.mean(errors)), points


def image_use(run: Path, data: Path, steps: int = 15, weights: str = "best") -> list[ImageUse]:
    """Every (poses, frames) pair of `data`'s training episodes, own frames first for each; `weights`
    "last" measures checkpoint.pt instead of best.pt."""
    policy = load_policy(run, weights)
    network = getattr(policy, "network", None)
    if not isinstance(network, QDMRNN):
        raise TrainError(f"{run}: image_use measures qdm runs only")
    camera = network.config.camera
    dataset = open_dataset(data)
    episodes = {}
    for entry in dataset.episodes:
        if entry.get("split", "train") != "train":
            continue
        with dataset.open_episode(entry) as episode:
            poses = pose_of(episode["obs/ee_pos"][()], episode["obs/gripper"][()])
            episodes[str(entry.get("position", entry["file"]))] = (np.asarray(episode.frames(camera)[()]), poses)
    shortest = min(len(poses) for _, poses in episodes.values())
    steps = min(steps, (shortest - 1) // network.config.horizon)
    if len(episodes) < 2 or steps < 1:
        raise TrainError(f"{data}: image_use needs two training episodes of at least "
                         f"{network.config.horizon + 1} frames")
    rows = []
    for name, (own_frames, poses) in episodes.items():
        _, own_points = _rollout(network, own_frames, poses, steps)
        for other in [name, *(o for o in episodes if o != name)]:
            error, points = _rollout(network, episodes[other][0], poses, steps)
            rows.append(ImageUse(name, other, error, float(np.abs(points - own_points).mean())))
    return rows


def main(run: Annotated[Path, typer.Argument(help="a qdm run directory")],
         data: Annotated[Path, typer.Option("--data", help="the dataset it was trained on")],
         steps: Annotated[int, typer.Option("--steps", help="teacher-forced inputs from the start")] = 15,
         weights: Annotated[str, typer.Option("--weights", help="best (best.pt) | last (checkpoint.pt)")] = "best",
         ) -> None:
    """Print the pose error and the points' movement with own and swapped frames."""
    try:
        rows = image_use(run, data, steps, weights)
    except DplError as error:  # a bad run or dataset: one line, no traceback
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(2) from None
    typer.echo("| poses of | frames of | pose error | points moved |\n|---|---|---|---|")
    for row in rows:
        typer.echo(f"| {row.poses_of} | {row.frames_of} | {row.pose_error:.4f} | {row.points_moved:.4f} |")


if __name__ == "__main__":
    typer.run(main)
