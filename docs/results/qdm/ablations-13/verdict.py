"""Each ablation against the model by the plan fixed before any result: the mean of its ten cells.

    cd docs/results/qdm && python ablations-13/verdict.py attempt-13/trials ablations-13/trials

Reads NAME-eN-WEIGHTS/trials.json under each directory (summary.py's layout). The ten cells are the raw and
averaged weights at 8000, 8500, 9000, 9500 and 10,000 epochs, 50 trials each; `cosine` is the model
(attempt 13). While some cells of a run are not measured yet, its mean is given as the range that the
missing cells (0 to 50 successes each) leave open, and the verdict is given only once that range is
wholly below or wholly at or above the model's mean.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "attempt-12"))
from summary import load  # noqa: E402

MODEL = "cosine"
CELLS = [(epoch, weights) for epoch in (8000, 8500, 9000, 9500, 10000) for weights in ("ema", "last")]


def successes(trials: dict) -> int:
    return sum(bool(t["success"]) for t in trials.values())


def main(roots: list[Path]) -> None:
    cells = {}
    for root in roots:
        cells.update(load(root))
    runs = sorted({run for run, _, _ in cells}, key=lambda run: (run != MODEL, run))
    if MODEL not in runs or any((MODEL, e, w) not in cells for e, w in CELLS):
        raise SystemExit(f"{MODEL}: the model's ten cells are not all under {', '.join(map(str, roots))}")
    model = sum(successes(cells[(MODEL, e, w)]) for e, w in CELLS) / len(CELLS)
    print("| run | " + " | ".join(f"{e} {'avg' if w == 'ema' else 'raw'}" for e, w in CELLS)
          + " | cells | mean of 50 | against the model |")
    print("|---|" + "---|" * len(CELLS) + "---|---|---|")
    for run in runs:
        counts = [successes(cells[(run, e, w)]) if (run, e, w) in cells else None for e, w in CELLS]
        measured = [c for c in counts if c is not None]
        if not measured:
            continue
        low = sum(measured) / len(CELLS)
        high = (sum(measured) + 50 * (len(CELLS) - len(measured))) / len(CELLS)
        mean = f"{low:.1f}" if low == high else f"{low:.1f}–{high:.1f}"
        if run == MODEL:
            verdict = "the model"
        elif high < model:
            verdict = f"**lower** (under {model:.1f})"
        elif low >= model:
            verdict = f"not lower (at or over {model:.1f})"
        else:
            verdict = "open"
        print(f"| {run} | " + " | ".join("–" if c is None else str(c) for c in counts)
              + f" | {len(measured)}/{len(CELLS)} | {mean} | {verdict} |")


if __name__ == "__main__":
    main([Path(arg) for arg in sys.argv[1:]])
