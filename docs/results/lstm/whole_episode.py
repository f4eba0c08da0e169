"""Side check: does an LSTM that remembers the whole episode beat ProMP where the paper's windows do not?

Paper 002's LSTM reads independent windows of n_x frames, so mid-reach it cannot know when the reach
began or where it started. This one runs over each episode from its first frame, its state carried
through (causal: frame t sees frames 0..t only), 50 units and one linear layer as the paper's, trained
on whole min-max-normalized, Gaussian-filtered episodes (as lstm_spec does for windows) with eq. (1)
per frame, Adam 1e-3 with a cosine decay, batches of 8 episodes. It is not a model of `dpl train`: a
check of the README's diagnosis, in its own process.

Usage (OUT from `dpl reproduce lstm --out OUT`; TRAIN is OUT/data/handover or OUT/data/handover-5speed):
    python docs/results/lstm/whole_episode.py OUT TRAIN [--epochs 3000] [--filter-sigma 0.2]
Prints eq. (3) in joint space [rad] on OUT/data/handover's test and train splits at the seven time
scales, beside OUT/runs/lstm-1speed and OUT/runs/promp.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from dpl_data.dataset import open_dataset  # noqa: E402
from dpl_data.normalization import MinMax  # noqa: E402
from teleop.scenes import make_scene  # noqa: E402
from train.eval.trajectory_error import TIME_SCALES, held_out_episodes, offline_errors, run_predictor  # noqa: E402
from train.models.lstm import LSTMConfig  # noqa: E402
from train.models.lstm_spec import episode_features  # noqa: E402


class WholeEpisodeLSTM(nn.Module):
    def __init__(self, hidden: int = 50) -> None:
        super().__init__()
        self.lstm = nn.LSTM(6, hidden, batch_first=True)
        self.out = nn.Linear(hidden, 7)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.lstm(x)[0])


def training_episodes(data: Path, filter_sigma_s: float) -> list[tuple[np.ndarray, np.ndarray]]:
    dataset, config = open_dataset(data), LSTMConfig(filter_sigma_s=filter_sigma_s)
    episodes = []
    for entry in dataset.episodes:
        if entry.get("split", "train") == "train":
            with dataset.open_episode(entry) as episode:
                human, joints = episode_features(episode, config, dataset.rate_hz)
            episodes.append((human.astype(np.float32), joints.astype(np.float32)))
    return episodes


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out", type=Path)
    parser.add_argument("train", type=Path)
    parser.add_argument("--epochs", type=int, default=3000)
    parser.add_argument("--filter-sigma", type=float, default=LSTMConfig().filter_sigma_s,
                        help="Gaussian filter over time of the training episodes [s] (0: none)")
    args = parser.parse_args()
    torch.set_num_threads(2)
    torch.manual_seed(0)
    episodes = training_episodes(args.train, args.filter_sigma)
    human_all, joints_all = np.concatenate([h for h, _ in episodes]), np.concatenate([j for _, j in episodes])
    human_range, joint_range = MinMax(human_all.min(0), human_all.max(0)), MinMax(joints_all.min(0), joints_all.max(0))
    longest = max(len(h) for h, _ in episodes)
    x, y, mask = torch.zeros(len(episodes), longest, 6), torch.zeros(len(episodes), longest, 7), \
        torch.zeros(len(episodes), longest)
    for k, (h, j) in enumerate(episodes):  # padded at the end: causal, so the padding never reaches a real frame
        x[k, :len(h)] = torch.from_numpy(human_range.apply(h))
        y[k, :len(h)] = torch.from_numpy(joint_range.apply(j))
        mask[k, :len(h)] = 1
    net = WholeEpisodeLSTM()
    optimizer = torch.optim.Adam(net.parameters(), 1e-3)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, args.epochs)
    generator = torch.Generator().manual_seed(0)
    for epoch in range(args.epochs):
        for batch in torch.randperm(len(episodes), generator=generator).split(8):
            frame_rmse = ((net(x[batch]) - y[batch]) ** 2).mean(-1).clamp_min(1e-12).sqrt()  # eq. (1)
            loss = (frame_rmse * mask[batch]).sum() / mask[batch].sum()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        schedule.step()
        if epoch % (args.epochs // 10 or 1) == 0:
            print(f"epoch {epoch}: loss {loss.item():.4f}", flush=True)

    @torch.no_grad()
    def whole_episode(human: np.ndarray) -> np.ndarray:
        return joint_range.invert(net(torch.from_numpy(human_range.apply(human))[None])[0].numpy())

    predictors = {"whole episode": whole_episode}
    for name in ("lstm-1speed", "promp"):
        predictors[name] = run_predictor(args.out / "runs" / name)[1]
    data = args.out / "data" / "handover"
    print("| split | method | " + " | ".join(f"{s:g}x" for s in TIME_SCALES) + " |")
    print("|---" * (len(TIME_SCALES) + 2) + "|")
    scene = make_scene("handover")
    try:
        for split in ("test", "train"):
            rows = offline_errors(predictors, held_out_episodes(data, split), scene.forward_kinematics)
            for name in predictors:
                errors = [row.joint_rad[0] for row in rows if row.method == name]
                print(f"| {split} | {name} | " + " | ".join(f"{e:.3f}" for e in errors) + " |")
    finally:
        scene.close()


if __name__ == "__main__":
    main()
