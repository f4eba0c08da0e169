"""Teacher-forced, the raw weights against their moving average (this folder's image_use files).

The raw weights' files are attempt 10's, and past 9000, where attempt 10's run was lost, this folder's.

    python docs/results/qdm/attempt-11/compare.py   # writes compare.png beside this file

From each `image_use` table: the pose error with a demonstration's own frames at A, C and E (mean), how
far B's predicted y for t+T strays from the recorded y over steps 1-7 of the onset (the most), and how far
D's lands from it at step 7, as attempt 10's README reads them.
"""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).parent
ATTEMPT_10 = HERE.parent / "attempt-10"


def read(path: Path) -> dict[str, float]:
    """{'pose': mean own-frames pose error at A, C, E; 'B': max |predicted - recorded| y over steps 1-7,
    'D': |predicted - recorded| y at step 7 [cm]}."""
    errors, onset = [], {}
    for line in path.read_text().splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 4 and cells[0] == cells[1] and cells[0] in "ACE" and re.match(r"[\d.]+$", cells[2]):
            errors.append(float(cells[2]))
        if len(cells) == 10 and cells[0] in ("B", "D") and cells[1] in ("(recorded)", cells[0]):
            onset[(cells[0], cells[1] == "(recorded)")] = [float(c) for c in cells[3:10]]  # steps 1-7
    gaps = {p: [100 * abs(a - b) for a, b in zip(onset[(p, False)], onset[(p, True)], strict=True)] for p in "BD"}
    return {"pose": sum(errors) / len(errors), "B": max(gaps["B"]), "D": gaps["D"][-1]}


def series(pattern: str, *folders: Path) -> tuple[list[int], list[dict[str, float]]]:
    found = sorted((int(m[1]), p) for folder in folders for p in folder.glob("image_use-*.md")
                   if (m := re.match(pattern, p.name)))
    return [e for e, _ in found], [read(p) for _, p in found]


def main() -> None:
    # this run's raw weights are attempt 10's; past 9000, where attempt 10's run was lost, they were measured here
    raw = series(r"image_use-(?:cups10|raw)-e(\d+)\.md$", ATTEMPT_10, HERE)
    ema = series(r"image_use-ema-e(\d+)\.md$", HERE)
    figure, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, key, title in zip(axes, ("pose", "B", "D"), ("pose error at A, C, E (own frames)",
                                                         "B: most |y(t+T) - recorded|, steps 1-7 [cm]",
                                                         "D: |y(t+T) - recorded| at step 7 [cm]"), strict=True):
        for (epochs, rows), label in ((raw, "raw weights (attempt 10)"), (ema, "moving average 0.999")):
            ax.plot(epochs, [r[key] for r in rows], "o-", label=label)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
    axes[0].set_yscale("log")
    axes[0].legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(HERE / "compare.png", dpi=110)


if __name__ == "__main__":
    main()
