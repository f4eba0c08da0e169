"""This run's training curve beside attempt 12's two runs of 2000 epochs (the same data, seed and recipe).

    python docs/results/qdm/attempt-13/curves.py   # reads metrics-cosine.csv here and ../attempt-12/metrics-*.csv

metrics-cosine.csv is a copy of the run's metrics.csv at the epoch it had reached. The pose error is the
training one (decoded pose against the recorded, normalized units, with the training noise on), noisy from
epoch to epoch; the thick line is its median over 50 epochs.
"""

from __future__ import annotations

import runpy
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).parent
RUNS = {"attempt 13: cosine over 10,000": (HERE / "metrics-cosine.csv", "tab:green"),
        "attempt 12: constant": (HERE.parent / "attempt-12" / "metrics-constant.csv", "tab:blue"),
        "attempt 12: cosine over 2000": (HERE.parent / "attempt-12" / "metrics-cosine.csv", "tab:orange")}
WINDOW = 50
# attempt 12's reader and running median, not a copy of them (its folder's name is no module's name)
_ATTEMPT_12 = runpy.run_path(str(HERE.parent / "attempt-12" / "curves.py"))
read, running_median = _ATTEMPT_12["read"], _ATTEMPT_12["running_median"]


def main() -> None:
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True, height_ratios=(3, 1))
    for name, (path, colour) in RUNS.items():
        run = read(path)
        top.plot(run["epoch"], run["train_pose_error"], color=colour, alpha=0.2, linewidth=0.5)
        top.plot(run["epoch"], running_median(run["train_pose_error"], WINDOW), color=colour, linewidth=2,
                 label=f"{name} (median over {WINDOW} epochs)")
        bottom.plot(run["epoch"], run["lr"], color=colour, linewidth=2, label=name)
    top.set_yscale("log")
    top.set_ylabel("training pose error (normalized)")
    top.set_title("qdm, attempt 11's recipe: the cosine schedule over the paper's 10,000 epochs")
    top.legend()
    top.grid(alpha=0.3, which="both")
    bottom.set_ylabel("Adam's rate")
    bottom.set_xlabel("epoch")
    bottom.set_xlim(0, 10_000)
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(HERE / "curves.png", dpi=110)


if __name__ == "__main__":
    main()
