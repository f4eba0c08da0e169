"""The pieces of a reproduction's REPORT.md: training table, the paper beside ours, picture links, timings.

Pure functions of what the run left on disk and of the trial results, so that
they are tested on synthetic ones (tests/test_reproduce_helpers.py).
"""

from __future__ import annotations

import csv
import io
import os
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from train.eval.reproduce import PICTURES, Column, RunPlan, eval_dir
from train.eval.table import cells
from train.eval.trial import TrialResult


@dataclass(frozen=True)
class PaperColumn:
    """A column of a paper's success table [%] per row, and our trials it stands beside.

    ours: controller label, the conditions whose trials count (a moving-towel column takes both
    directions, each its own row), command rate [Hz].
    """

    label: str
    rates: dict[str, float]
    ours: tuple[str, tuple[str, ...], float]


@dataclass
class Stages:
    """Wall time of each stage [s], in order (for the report's timing line)."""

    seconds: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        began = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - began

    def line(self) -> str:
        parts = [f"{name} {_duration(s)}" for name, s in self.seconds.items()]
        return f"Wall time: {', '.join(parts)}; total {_duration(sum(self.seconds.values()))}."


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


@dataclass(frozen=True)
class TrainingSummary:
    """What metrics.csv says about a run: the epochs it reached and its last training loss."""

    epochs: int
    last_loss: float | None


def training_summary(metrics_csv: str) -> TrainingSummary:
    """Rows of metrics.csv (one per finished epoch) and the last row's train_loss."""
    rows = list(csv.DictReader(io.StringIO(metrics_csv)))
    if not rows:
        return TrainingSummary(0, None)
    try:
        loss = float(rows[-1]["train_loss"])
    except (KeyError, TypeError, ValueError):
        loss = None
    return TrainingSummary(len(rows), loss)


def run_summary(run: Path) -> TrainingSummary:
    path = run / "metrics.csv"
    return training_summary(path.read_text(encoding="utf-8")) if path.is_file() else TrainingSummary(0, None)


def training_table(plans: Sequence[RunPlan], runs: dict[str, Path], asked: int | None) -> str:
    """Markdown: per run its flags, the epochs reached (metrics.csv rows) beside the paper's, its last loss."""
    lines = ["| run | config | epochs reached | epochs asked | paper's epochs | last training loss |",
             "|---|---|---|---|---|---|"]
    for plan in plans:
        summary = run_summary(runs[plan.name])
        batch = {} if plan.batch_size is None else {"batch_size": plan.batch_size}
        schedule = {} if plan.lr_schedule == "constant" else {"lr_schedule": plan.lr_schedule}
        flags = ", ".join(f"{k}={v}" for k, v in {**plan.config, **batch, **schedule}.items()) or "the paper's"
        loss = "–" if summary.last_loss is None else f"{summary.last_loss:.4g}"
        shown = "–" if plan.paper_epochs is None else asked or "– (as they stand)"  # ProMP has no epochs
        reached = "fitted (closed form)" if plan.paper_epochs is None else summary.epochs
        lines.append(f"| {plan.name} | {flags} | {reached} | {shown} | {plan.paper_epochs or '–'} | {loss} |")
    return "\n".join(lines) + "\n"


def beside_paper(results: Sequence[TrialResult], paper: Sequence[PaperColumn], rows: Sequence[str]) -> str:
    """Markdown: for each paper column, the paper's success [%] and ours [%] (k/n) per row, then Ave."""
    all_cells = cells(results)
    heads = []
    for column in paper:
        controller, conditions, hz = column.ours
        heads += [f"{column.label}: paper", f"ours: {controller} ({', '.join(conditions)}, {hz:g} Hz)"]
    lines = ["| Pos. | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for row in [*rows, "Ave."]:
        values = []
        for column in paper:
            controller, conditions, hz = column.ours
            present = [c for c in all_cells if c.column[0] == controller and c.column[1] in conditions
                       and c.column[2] == hz and (c.row == row or (row == "Ave." and c.row in rows))]
            trials = sum(len(c.results) for c in present)
            successes = sum(c.successes for c in present)
            values += [_percent(column.rates.get(row)),
                       f"{100 * successes / trials:.0f} ({successes}/{trials})" if trials else ""]
        lines.append(f"| {row} | " + " | ".join(values) + " |")
    return "\n".join(lines) + "\n"


def _percent(value: float | None) -> str:
    return "" if value is None else f"{value:g}"


def picture_links(out: Path, columns: Sequence[Column]) -> str:
    """Markdown list of the pictures each evaluation drew, as paths relative to OUT."""
    lines = []
    for column in columns:
        folder = eval_dir(out, column)
        found = [name for name in PICTURES if (folder / name).is_file()]
        if found:
            links = ", ".join(f"[{name.removesuffix('.png')}]({(folder / name).relative_to(out).as_posix()})"
                              for name in found)
            lines.append(f"- {column.name} at {column.command_hz:g} Hz ({', '.join(column.conditions)}): "
                         f"{links}")
    return "\n".join(lines) + "\n"


def write_report(out: Path, sections: Sequence[str]) -> Path:
    """OUT/REPORT.md, written whole (temporary name, then rename)."""
    report = out / "REPORT.md"
    partial = out / ".REPORT.md.partial"
    partial.write_text("\n".join(sections), encoding="utf-8")
    os.replace(partial, report)
    return report
