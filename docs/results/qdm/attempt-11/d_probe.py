"""Where does D go wrong? What each attention point follows, and the model's teacher-forced path over the whole
episode (not only the onset that `image_use` measures).

    python d_probe.py SNAP --data DATA/stack --also DATA/stack-bd [--weights ema]

Prints, per point: its x in the first frame at each position, the share of the cups' move it follows there
(qdm_spec._cup_points, what the shift augmentation moves it by), its x's spread over each episode and its
correlation with the hand's y over the trained episodes. Then, per position, the largest |predicted - recorded|
y of t+T in each window of 10 steps, fed the recorded poses and frames.
"""

from pathlib import Path
from typing import Annotated

import numpy as np
import torch
import typer

from teleop.scenes.stack import StackScene
from train.eval.image_use import _episodes, _images, _qdm_network, _rollout
from train.models.qdm_spec import _cup_points

WINDOW = 10


def main(snap: Annotated[Path, typer.Argument()], data: Annotated[Path, typer.Option()],
         also: Annotated[Path, typer.Option()], weights: str = "ema") -> None:
    network = _qdm_network(snap, weights)
    episodes = {**_episodes(data, network.config.camera, None), **_episodes(also, network.config.camera, None)}
    names = sorted(episodes)
    trained = [n for n in names if n in StackScene.training_positions]
    with torch.no_grad():
        points = {n: network.encoder(_images(episodes[n][0])).numpy() for n in names}  # (N, K, 2)
    reference = {"reference_images": torch.from_numpy(np.stack([episodes[n][0][0] for n in trained])),
                 "reference_y": torch.tensor([StackScene.positions[n] for n in trained])}
    config = network.config
    follows = _cup_points(network.encoder, reference, config.points, config.shift_point_x_per_m).numpy()
    hand = np.concatenate([episodes[n][1][:, 0] for n in trained])
    print("| point | first-frame x at " + ", ".join(names) + " | follows the cups | x's SD over the episode at "
          + ", ".join(names) + " | r with the hand's y |")
    print("|---|---|---|---|---|")
    for k in range(config.points):
        x = np.concatenate([points[n][:, k, 0] for n in trained])
        print(f"| {k} | {', '.join(f'{points[n][0, k, 0]:.3f}' for n in names)} | {follows[k]:.2f} | "
              f"{', '.join(f'{points[n][:, k, 0].std():.3f}' for n in names)} | {np.corrcoef(hand, x)[0, 1]:.2f} |")
    horizon = config.horizon
    print(f"\nTeacher-forced, the largest |predicted - recorded| y of t+T [cm] in windows of {WINDOW} steps:\n")
    for n in names:
        frames, poses = episodes[n]
        steps = (len(poses) - 1) // horizon
        _, _, predicted = _rollout(network, frames, poses, steps)
        recorded = poses[horizon: steps * horizon + 1: horizon, 0]
        off = np.abs(np.array(predicted) - recorded) * 100
        print(f"- {n}: " + ", ".join(f"{off[i:i + WINDOW].max():.1f}" for i in range(0, steps, WINDOW)))


if __name__ == "__main__":
    typer.run(main)
