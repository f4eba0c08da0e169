"""Pictures of an evaluation: end-effector paths per trial (paper 000, Fig. 4) and the lower LSTMs' hidden
states in two PCA dimensions coloured by position or direction (paper 000 Fig. 5, paper 001 Fig. 5).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from train.eval.table import row_of  # noqa: E402
from train.eval.trial import TrialResult  # noqa: E402

MAX_GROUPS = 10  # rows of the trajectory figure; more cells than this are left out (the CSV has them all)
AXES = ("x", "y", "z")


def _groups(results: Sequence[TrialResult]) -> dict[str, list[TrialResult]]:
    groups: dict[str, list[TrialResult]] = {}
    for r in results:
        groups.setdefault(f"{r.controller} · {r.spec.condition} · {row_of(r)}", []).append(r)
    return groups


def trajectories(results: Sequence[TrialResult], path: Path) -> Path:
    """One row per (controller, condition, position), x/y/z [m] over time [s]: green success, red failure."""
    groups = list(_groups(results).items())[:MAX_GROUPS]
    paths = np.concatenate([r.ee_path for r in results])
    moving = [k for k in range(3) if np.ptp(paths[:, k]) > 1e-6] or [0]  # the stack's arm never leaves x = 0
    fig, axes = plt.subplots(len(groups), len(moving), figsize=(3.7 * len(moving), 2.0 * len(groups) + 0.6),
                             squeeze=False, sharex="row")
    for (label, trials), row in zip(groups, axes, strict=True):
        for r in trials:
            t = np.arange(len(r.ee_path)) / r.spec.command_hz
            for k, ax in zip(moving, row, strict=True):
                ax.plot(t, r.ee_path[:, k], color="tab:green" if r.success else "tab:red", lw=0.9, alpha=0.8)
        successes = sum(r.success for r in trials)
        row[0].set_title(f"{label}: {successes}/{len(trials)} succeeded", loc="left", fontsize=9)
        for k, ax in zip(moving, row, strict=True):
            ax.set_ylabel(f"ee {AXES[k]} [m]", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def principal_components(states: np.ndarray, count: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Mean (S,) and the first `count` principal axes (count, S) of states (N, S), by SVD."""
    mean = states.mean(axis=0)
    _, _, vt = np.linalg.svd(states - mean, full_matrices=False)
    return mean, vt[:count]


def hidden_state_pca(results: Sequence[TrialResult], path: Path) -> Path:
    """PC1-PC2 paths of the lower LSTMs' hidden states, one line per trial, coloured by its row."""
    kept = [r for r in results if r.hidden is not None and len(r.hidden) > 1]
    mean, axes = principal_components(np.concatenate([r.hidden for r in kept]))
    rows = list(dict.fromkeys(row_of(r) for r in kept))
    colours = plt.get_cmap("viridis")(np.linspace(0, 1, max(len(rows), 2)))
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    for r in kept:
        projected = (r.hidden - mean) @ axes.T
        colour = colours[rows.index(row_of(r))]
        ax.plot(projected[:, 0], projected[:, 1], color=colour, lw=0.8, alpha=0.8)
        ax.plot(*projected[0], "o", color=colour, ms=3)
    for row, colour in zip(rows, colours, strict=False):
        ax.plot([], [], color=colour, label=row)
    ax.legend(title="position", fontsize=8)
    ax.set_xlabel("PC1")
    ax.set_ylabel("PC2")
    ax.set_title(f"lower LSTMs' hidden states ({kept[0].controller})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def attention_frames(results: Sequence[TrialResult], path: Path) -> Path | None:
    """The frames the policy saw in the first trial that kept any, its attention points drawn on them."""
    trial = next((r for r in results if r.extras.get("snapshots")), None)
    if trial is None:
        return None
    shots = [(f"inference {inference}", frame, points) for inference, frame, points in trial.extras["snapshots"]]
    title = f"attention points, {trial.controller} at {row_of(trial)} ({trial.spec.condition})"
    return points_strip(shots, title, path)


def points_strip(shots: Sequence[tuple[str, np.ndarray, np.ndarray]], title: str, path: Path) -> Path:
    """A row of (caption, frame (H, W, 3), points (K, 2) in [0, 1]); point k has the same colour in every frame."""
    fig, axes = plt.subplots(1, len(shots), figsize=(2.6 * len(shots), 2.4), squeeze=False)
    for (caption, frame, points), ax in zip(shots, axes[0], strict=True):
        height, width = frame.shape[:2]
        ax.imshow(frame)
        ax.scatter(points[:, 0] * (width - 1), points[:, 1] * (height - 1), s=30, c=np.arange(len(points)),
                   cmap="autumn", edgecolors="white", linewidths=0.6)
        ax.set_title(caption, fontsize=8)
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

