"""Side experiment of attempt 3: do qdm's points follow the cups under the linear or the heatmap decoder?

The encoder and one image decoder alone (no LSTM, no poses), trained for a fixed
wall time on every third frame of the training demonstrations (A, C, E), then the
points on the first frame of every position, B and D included (never trained):

    python docs/results/qdm/attempt-3/decoders.py heatmap 240 --data STACK --also STACK_BD
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import numpy as np
import torch
import typer
from torch import nn

from dpl_data.dataset import open_dataset
from train.models.qdm import HeatmapDecoder, PointEncoder, reconstruction_size, reconstruction_target


def _frames(root: Path) -> dict[str, np.ndarray]:
    """position -> every third head-camera frame of each episode of `root`."""
    dataset = open_dataset(root)
    out = {}
    for entry in dataset.episodes:
        with dataset.open_episode(entry) as episode:
            out[str(entry["position"])] = np.asarray(episode.frames("head")[::3])
    return out


def _tensor(frames: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255


def main(decoder: Annotated[str, typer.Argument(help="heatmap | linear")],
         seconds: Annotated[float, typer.Argument(help="training wall time")],
         data: Annotated[Path, typer.Option("--data", help="training demonstrations (A, C, E)")],
         also: Annotated[Path, typer.Option("--also", help="demonstrations of untrained positions")]) -> None:
    torch.manual_seed(0)
    torch.set_num_threads(1)
    trained, untrained = _frames(data), _frames(also)
    frames = _tensor(np.concatenate(list(trained.values())))
    size = reconstruction_size(tuple(frames.shape[2:]))
    encoder = PointEncoder(5, 0.01)
    head = HeatmapDecoder(5, size, 0.05) if decoder == "heatmap" else nn.Linear(10, size[0] * size[1])
    optimizer = torch.optim.Adam([*encoder.parameters(), *head.parameters()], 1e-3)
    target = reconstruction_target(frames[None], size)[0]
    start, steps = time.time(), 0
    while time.time() - start < seconds:
        batch = torch.randint(0, len(frames), (32,))
        loss = ((head(encoder(frames[batch]).flatten(1)) - target[batch]) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        steps += 1
    typer.echo(f"{decoder}: {steps} steps of 32 frames, reconstruction MSE {loss.item():.5f}")
    typer.echo("| position | " + " | ".join(f"point {k} x" for k in range(5)) + " |\n|---" * 1 + "|---" * 5 + "|")
    with torch.no_grad():
        for name, shots in sorted({**trained, **untrained}.items()):
            x = encoder(_tensor(shots[:1]))[0, :, 0]
            typer.echo(f"| {name} | " + " | ".join(f"{v:.2f}" for v in x.tolist()) + " |")


if __name__ == "__main__":
    typer.run(main)
