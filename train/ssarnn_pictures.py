"""Pictures of a Stochastic SARNN run on one recorded episode (paper 001, Fig. 4 and 6, Table IV).

The run's policy steps through the episode's recorded frames (the model sees
what the robot saw; its predictions are for the next frame) and four PNGs show:

- `ssarnn_points.png`: encoder points (blue circles) and decoder points (red
  crosses) on a strip of left and right frames, the overlap columns shaded;
- `ssarnn_images.png`: the predicted images of t+1 under the recorded ones;
- `ssarnn_joints.png`: the predicted joint means with +-1 and 2 standard deviations
  as bands, against the demonstration;
- `ssarnn_point_distance.png`: the mean left-right attention point distance over
  time for encoder and decoder points (paper 001, Fig. 6), whose mean over the
  episode is Table IV's figure.

`python -m train.ssarnn_pictures RUN --data DATASET [--episode N] --out DIR`.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from dpl_data.dataset import Dataset  # noqa: E402
from train.policy import load_policy  # noqa: E402

CLOSEST_PAIRS = 10  # paper 001, Sec. V-C: the 10 closest left-right pairs per time step


@dataclass
class EpisodeReplay:
    """The policy's outputs at every frame t of an episode (predictions are for t+1).

    mean, std: (T, 9) in the joints' units (std NaN without variance); target: (T, 9) recorded;
    encoder, decoder: (T, C, K, 2) image coordinates in [0, 1]; predicted, recorded: (T, C, H, W, 3) uint8.
    """

    mean: np.ndarray
    std: np.ndarray
    target: np.ndarray
    encoder: np.ndarray
    decoder: np.ndarray
    predicted: np.ndarray
    recorded: np.ndarray
    names: list[str]
    overlap_start: np.ndarray  # (C,) first overlap column of each camera
    overlap_px: int


def replay(run: Path, dataset: Dataset, episode: int) -> EpisodeReplay:
    """Step the run's policy through the recorded frames of `episode`."""
    policy = load_policy(run)
    cameras = policy.config.cameras
    with dataset.open_episode(episode) as recorded:
        joints = np.concatenate([recorded["obs/joints"], recorded["obs/gripper"]], axis=-1)
        images = np.stack([np.asarray(recorded.frames(c)[()]) for c in cameras], axis=1)
    policy.reset()
    out: dict[str, list] = {"mean": [], "std": [], "encoder": [], "decoder": [], "predicted": []}
    for t in range(len(joints)):
        obs = {"obs/joints": joints[t, :8], "obs/gripper": joints[t, 8:]}
        obs.update({f"obs/images/{c}": images[t, k] for k, c in enumerate(cameras)})
        out["mean"].append(policy.step(obs)[0])
        out["std"].append(np.full(9, np.nan) if policy.variance is None else np.sqrt(policy.variance))
        out["encoder"].append(policy.points["encoder"])
        out["decoder"].append(policy.points["decoder"])
        out["predicted"].append(policy.predicted_images)
    windows = policy.network.windows
    width = images.shape[3]
    start = (windows.start.numpy() * (width - 1)).round().astype(int)
    overlap = int(round(windows.span * (width - 1))) + 1
    return EpisodeReplay(**{k: np.stack(v) for k, v in out.items()}, target=joints, recorded=images,
                         names=list(policy.names), overlap_start=start, overlap_px=overlap)


def point_distance(left: np.ndarray, right: np.ndarray, start: np.ndarray, overlap_px: int, width: int,
                   pairs: int = CLOSEST_PAIRS) -> np.ndarray:
    """(T, K, 2) left and right image points -> (T,) mean distance of the `pairs` closest left-right pairs.

    Distances are measured in overlap-window coordinates (x across the overlap, y down the image, both
    0..1), where a scene point at the calibrated depth has the same coordinates in both images.
    """
    span = (overlap_px - 1) / (width - 1)
    to_window = [lambda p, s=s: np.stack([(p[..., 0] - s / (width - 1)) / span, p[..., 1]], -1) for s in start]
    a, b = to_window[0](left), to_window[1](right)
    distance = np.linalg.norm(a[:, :, None] - b[:, None, :], axis=-1).reshape(len(a), -1)  # (T, K*K)
    return np.sort(distance, axis=1)[:, : min(pairs, distance.shape[1])].mean(axis=1)


def _frames(count: int, steps: int) -> np.ndarray:
    return np.unique(np.linspace(0, count - 2, steps).round().astype(int))


def draw_points(r: EpisodeReplay, out: Path, steps: int = 8) -> None:
    frames, cams = _frames(len(r.mean), steps), r.recorded.shape[1]
    height, width = r.recorded.shape[2:4]
    fig, axes = plt.subplots(cams, len(frames), figsize=(1.6 * len(frames), 1.7 * cams + 0.4), squeeze=False)
    for col, t in enumerate(frames):
        for cam in range(cams):
            ax = axes[cam, col]
            ax.imshow(r.recorded[t, cam], interpolation="nearest", extent=(-0.5, width - 0.5, height - 0.5, -0.5))
            if cams == 2:
                ax.axvspan(r.overlap_start[cam] - 0.5, r.overlap_start[cam] + r.overlap_px - 0.5, color="yellow",
                           alpha=0.15)
            ep, dp = r.encoder[t, cam] * [width - 1, height - 1], r.decoder[t, cam] * [width - 1, height - 1]
            ax.plot(ep[:, 0], ep[:, 1], "o", mfc="none", mec="tab:blue", ms=5, mew=1.2)
            ax.plot(dp[:, 0], dp[:, 1], "x", color="tab:red", ms=5, mew=1.2)
            ax.set_xticks([])
            ax.set_yticks([])
            if col == 0:
                ax.set_ylabel(["left", "right"][cam], fontsize=8)
        axes[0, col].set_title(f"t = {t}", fontsize=8)
    fig.suptitle("attention points: encoder (blue o), decoder (red x, predicted for t+1); overlap shaded",
                 fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def draw_images(r: EpisodeReplay, out: Path, steps: int = 8) -> None:
    frames, cams = _frames(len(r.mean), steps), r.recorded.shape[1]
    fig, axes = plt.subplots(2 * cams, len(frames), figsize=(1.5 * len(frames), 1.55 * 2 * cams), squeeze=False)
    for col, t in enumerate(frames):
        for cam in range(cams):
            for row, (image, label) in enumerate(((r.recorded[t + 1, cam], "recorded t+1"),
                                                  (r.predicted[t, cam], "predicted"))):
                ax = axes[2 * cam + row, col]
                ax.imshow(image, interpolation="nearest")
                ax.set_xticks([])
                ax.set_yticks([])
                if col == 0:
                    ax.set_ylabel(f"{['left', 'right'][cam]}\n{label}", fontsize=7)
        axes[0, col].set_title(f"t = {t}", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def draw_joints(r: EpisodeReplay, out: Path) -> None:
    steps = np.arange(1, len(r.mean) + 1)  # the prediction made at t is for t+1
    fig, axes = plt.subplots(3, 3, figsize=(10, 6.5), sharex=True)
    for j, ax in enumerate(axes.flat):
        ax.plot(np.arange(len(r.target)), r.target[:, j], color="black", lw=1.2, label="demonstration")
        ax.plot(steps, r.mean[:, j], color="tab:orange", lw=1.0, label="predicted mean")
        if np.all(np.isfinite(r.std[:, j])):
            for k, alpha in ((2, 0.15), (1, 0.3)):
                ax.fill_between(steps, r.mean[:, j] - k * r.std[:, j], r.mean[:, j] + k * r.std[:, j],
                                color="tab:orange", alpha=alpha, lw=0)
        ax.set_title(r.names[j], fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("joints (rad; gripper 0 open .. 1 closed): mean with 1 and 2 predicted std bands", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def draw_point_distance(r: EpisodeReplay, out: Path) -> dict[str, float]:
    """Fig. 6 for one episode; returns Table IV's two means."""
    width = r.recorded.shape[3]
    ep = point_distance(r.encoder[:, 0], r.encoder[:, 1], r.overlap_start, r.overlap_px, width)
    dp = point_distance(r.decoder[:, 0], r.decoder[:, 1], r.overlap_start, r.overlap_px, width)
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.plot(ep, color="tab:orange", label=f"encoder points (mean {ep.mean():.3f})")
    ax.plot(dp, color="tab:blue", label=f"decoder points (mean {dp.mean():.3f})")
    ax.set_xlabel("time step")
    ax.set_ylabel("mean left-right distance\n(10 closest pairs, window units)", fontsize=8)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return {"encoder": float(ep.mean()), "decoder": float(dp.mean())}


def write_pictures(run: Path, dataset: Dataset, episode: int, out: Path) -> dict[str, float]:
    """All four PNGs of `run` on `episode` into `out`; returns the Table IV means (stereo runs)."""
    out.mkdir(parents=True, exist_ok=True)
    with torch.no_grad():
        r = replay(run, dataset, episode)
    draw_points(r, out / "ssarnn_points.png")
    draw_images(r, out / "ssarnn_images.png")
    draw_joints(r, out / "ssarnn_joints.png")
    figures = {"joint_mae": float(np.abs(r.mean[:-1] - r.target[1:]).mean())}
    if r.recorded.shape[1] == 2:
        figures.update(draw_point_distance(r, out / "ssarnn_point_distance.png"))
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    figures = write_pictures(args.run, Dataset(args.data), args.episode, args.out)
    print("  ".join(f"{k} {v:.4f}" for k, v in figures.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
