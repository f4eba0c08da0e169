"""Attempt 12's trials in one table: successes per run, epoch and weights, and how far snapshots agree.

    python docs/results/qdm/attempt-12/summary.py WORK/eval   # reads each NAME-eN-WEIGHTS/trials.json

The trials of the snapshots measured are committed beside it: `summary.py trials` gives summary.md.

Agreement is per trial (same position and seed): the share of the 50 trials that two snapshots of the
same run and weights decide the same way, beside the difference of their success counts. Attempt 11's
complaint was not the counts alone but which positions a snapshot got right.
"""

from __future__ import annotations

import collections
import itertools
import json
import re
import sys
from pathlib import Path

from train.eval.table import failure_counts

NAME = re.compile(r"(?P<run>[a-z]+)-e(?P<epoch>\d+)-(?P<weights>[a-z]+)$")


def load(root: Path) -> dict[tuple[str, int, str], dict[tuple[str, int], dict]]:
    cells = {}
    for path in sorted(root.glob("*/trials.json")):
        match = NAME.match(path.parent.name)
        if match is None:
            continue
        trials = json.loads(path.read_text(encoding="utf-8"))
        key = (match["run"], int(match["epoch"]), match["weights"])
        cells[key] = {(t["position"], t["seed"]): t for t in trials}
    return cells


def main(root: Path) -> None:
    cells = load(root)
    positions = sorted({p for trials in cells.values() for p, _ in trials})
    print("| run | epoch | weights | " + " | ".join(positions) + " | all | failures |")
    print("|---|---|---|" + "---|" * len(positions) + "---|---|")
    for (run, epoch, weights), trials in sorted(cells.items()):
        per = collections.Counter(p for (p, _), t in trials.items() if t["success"])
        count = collections.Counter(p for p, _ in trials)
        reasons = failure_counts(t["failure"] for t in trials.values() if not t["success"])
        print(f"| {run} | {epoch} | {weights} | " + " | ".join(f"{per[p]}/{count[p]}" for p in positions)
              + f" | **{sum(per.values())}/{len(trials)}** | {reasons} |")
    print()
    print("| run | weights | epochs | successes | same verdict |")
    print("|---|---|---|---|---|")
    groups = collections.defaultdict(list)
    for run, epoch, weights in cells:
        groups[(run, weights)].append(epoch)
    for (run, weights), epochs in sorted(groups.items()):
        epochs.sort()
        for early, late in itertools.pairwise(epochs):
            a, b = cells[(run, early, weights)], cells[(run, late, weights)]
            shared = a.keys() & b.keys()
            same = sum(a[k]["success"] == b[k]["success"] for k in shared)
            wins = [sum(c[k]["success"] for k in shared) for c in (a, b)]
            print(f"| {run} | {weights} | {early} → {late} | {wins[0]} → {wins[1]} | {same}/{len(shared)} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
