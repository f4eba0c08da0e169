"""Side check of attempt 6: is B's and D's drift in the encoder's points or in the LSTMs?

Teacher-forced on B's recorded poses (D's), the model is fed, instead of what its encoder sees in B's
frames, each point's mean over A's and C's frames at the same step (C's and E's for D), one point at a
time and all at once. If the drift towards A came from points that see B as A, midway points would
remove it; if it stays, the LSTMs turn inputs midway between two trained ones into a path towards one.

    python docs/results/qdm/attempt-6/midpoints.py SNAP DATA/stack DATA/stack-bd [--steps 12]

SNAP: a qdm run directory (checkpoint.pt is read); prints the predicted y (m) of t+T at each step.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from train.eval.image_use import _episodes, _images, _qdm_network


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run", type=Path)
    parser.add_argument("trained", type=Path)
    parser.add_argument("untrained", type=Path)
    parser.add_argument("--steps", type=int, default=12)
    args = parser.parse_args()
    network = _qdm_network(args.run, "last")
    horizon, k, steps = network.config.horizon, network.config.points, args.steps
    low, span = network.pose_low, network.pose_high - network.pose_low
    episodes = {**_episodes(args.trained, network.config.camera, "train"),
                **_episodes(args.untrained, network.config.camera, None)}
    with torch.no_grad():
        seen = {name: network.encoder(_images(frames[: steps * horizon: horizon])).reshape(steps, k, 2)
                for name, (frames, _) in episodes.items()}

    def rollout(name: str, points: torch.Tensor) -> str:
        """`name`'s recorded poses with `points` (steps, K, 2) in place of what the encoder sees."""
        poses, state, ys = episodes[name][1], network.initial_state(1), []
        encoder = network.encoder.forward
        try:
            with torch.no_grad():
                for s in range(steps):
                    network.encoder.forward = lambda _image, s=s: points[s: s + 1]
                    pose = (torch.from_numpy(poses[s * horizon]) - low) / span
                    predicted, _, state = network.step(torch.zeros(1, 3, 1, 1), pose[None].float(), state)
                    ys.append(f"{float(predicted[0, -1, 0] * span[0] + low[0]):+.3f}")
        finally:
            network.encoder.forward = encoder
        return " ".join(ys)

    for name, (left, right) in (("B", ("A", "C")), ("D", ("C", "E"))):
        own, mid = seen[name], (seen[left] + seen[right]) / 2
        print(f"{name}, recorded y:           " + " ".join(f"{y:+.3f}" for y in
                                                        episodes[name][1][horizon: (steps + 1) * horizon: horizon, 0]))
        print(f"{name}, its own points:       {rollout(name, own)}")
        for point in range(k):
            moved = own.clone()
            moved[:, point] = mid[:, point]
            print(f"{name}, point {point + 1} midway:      {rollout(name, moved)}")
        print(f"{name}, all points midway:    {rollout(name, mid)}")
        print(f"{name}'s points minus midway, mean |x|, |y|: "
              f"{float((own - mid)[..., 0].abs().mean()):.4f}, {float((own - mid)[..., 1].abs().mean()):.4f}")


if __name__ == "__main__":
    main()
