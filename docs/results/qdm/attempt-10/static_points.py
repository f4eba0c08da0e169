"""Side check of attempt 9: does a shift-trained qdm read the shift from the points that do not follow the cups?

`--shift` (before attempt 10) moved every attention point's x by 1.21 per metre of the shift, those on the
table and the robot too. At B and D those stay where they are. Teacher-forced on B's (D's) own frames and
poses, the model is fed its points with the points that do not follow the cups moved by +-OFFSET, as a
shifted A or C (C or E) would have shown them in training. If its predicted path moves with them, it reads
the shift from them, and at B and D, where they do not move, they tell it "an unshifted A, C or E".

    python docs/results/qdm/attempt-10/static_points.py SNAP DATA/stack DATA/stack-bd [--steps 8] [--offset 0.121]

SNAP: a qdm run directory (checkpoint.pt is read). Each point's share of following the cups is the one the
shift now uses (`qdm_spec._cup_points`); the others are moved by (1 - share) * OFFSET. Prints the predicted
y (m) of t+T at each step.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from dpl_data.dataset import Dataset
from train.eval.image_use import _episodes, _images, _qdm_network
from train.models.qdm_spec import _cup_points, collate, load_samples


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run", type=Path)
    parser.add_argument("trained", type=Path)
    parser.add_argument("untrained", type=Path)
    parser.add_argument("--steps", type=int, default=8)
    parser.add_argument("--offset", type=float, default=0.121)  # 0.1 m of shift at 1.21 per metre
    args = parser.parse_args()
    network = _qdm_network(args.run, "last")
    config, horizon, points = network.config, network.config.horizon, network.config.points
    low, span = network.pose_low, network.pose_high - network.pose_low
    samples = load_samples(Dataset(args.trained), config, "train")
    batch = collate(samples[:1], config)
    share = _cup_points(network.encoder, batch, points, config.shift_point_x_per_m).numpy()
    with torch.no_grad():
        first = network.encoder(batch["reference_images"].permute(0, 3, 1, 2).float() / 255.0)[..., 0].numpy()
    print(f"first-frame x of the training episodes (rows):\n{np.round(first, 3)}\n"
          f"share of the cups' move: {np.round(share, 2)}")
    for name, (frames, poses) in _episodes(args.untrained, config.camera, None).items():
        images = _images(frames[: (args.steps + 1) * horizon: horizon])[None]
        fed = ((torch.from_numpy(poses[: args.steps * horizon: horizon]) - low) / span)[None]
        recorded = poses[horizon: (args.steps + 1) * horizon: horizon, 0]
        print(f"{name} recorded          " + " ".join(f"{v:+.3f}" for v in recorded))
        for offset in (0.0, args.offset, -args.offset):
            moved = torch.zeros(1, 1, 2 * points)
            moved[0, 0, 0::2] = torch.from_numpy((1.0 - share) * offset).float()
            with torch.no_grad():
                _, _, outputs = network(images, fed, moved)
                y = network.decode_poses(outputs)[0, :, -1, 0] * span[0] + low[0]
            print(f"{name} others moved {offset:+.3f} " + " ".join(f"{v:+.3f}" for v in y.numpy()))


if __name__ == "__main__":
    main()
