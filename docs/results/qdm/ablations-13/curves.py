"""The two ablations' training curves beside the model's (attempt 13): the same data, seed, recipe and schedule.

    python docs/results/qdm/ablations-13/curves.py   # reads metrics-nohier.csv, metrics-nosoftmax.csv here

Each metrics-NAME.csv is a copy of the run's metrics.csv. The pose error is the training one (the pose the
network outputs, decoded where it predicts bins, against the recorded, normalized, with the training noise
on); the thick line is its median over 50 epochs.
"""

from __future__ import annotations

import runpy
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).parent
RUNS = {"the model (attempt 13)": (HERE.parent / "attempt-13" / "metrics-cosine.csv", "tab:green"),
        "without hierarchy (nohier)": (HERE / "metrics-nohier.csv", "tab:purple"),
        "without softmax (nosoftmax)": (HERE / "metrics-nosoftmax.csv", "tab:red")}
WINDOW = 50
# attempt 12's reader and running median, not a copy of them (its folder's name is no module's name)
_ATTEMPT_12 = runpy.run_path(str(HERE.parent / "attempt-12" / "curves.py"))
read, running_median = _ATTEMPT_12["read"], _ATTEMPT_12["running_median"]


def main() -> None:
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for name, (path, colour) in RUNS.items():
        run = read(path)
        ax.plot(run["epoch"], run["train_pose_error"], color=colour, alpha=0.15, linewidth=0.5)
        ax.plot(run["epoch"], running_median(run["train_pose_error"], WINDOW), color=colour, linewidth=2,
                label=f"{name}, to epoch {int(run['epoch'][-1])}")
    ax.set_yscale("log")
    ax.set_ylabel("training pose error (normalized)")
    ax.set_xlabel("epoch")
    ax.set_xlim(0, 10_000)
    ax.set_title(f"qdm and two ablations, attempt 13's recipe (median over {WINDOW} epochs)")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(HERE / "curves.png", dpi=110)


if __name__ == "__main__":
    main()
