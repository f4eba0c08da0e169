"""The success table in the papers' format: positions down, controller and condition across, Ave. last.

Paper 000's Table I gives success in % per position and column, Table III the
mean task time [s]; paper 002's Table II the hand-to-palm distance. One CSV row
per (controller, condition, command rate, position) holds all of them; the
markdown shows success as "% (k/n)" and the mean task time of the successes.
`reached` counts the trials whose criterion held at some check, kept or lost by
the end (robomimic and LeRobot stop a rollout at its first success, so this is
their success); the markdown lists it when some trial lost it. When a trial
failed, the markdown also counts why, by the kind of the scene's `failure()`
(the words before its ":"); trials.json keeps each trial's whole reason.
A moving-object condition fixes its start, so its row is the direction (A→E).
"""

from __future__ import annotations

import csv
import io
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from train.eval.conditions import condition_for
from train.eval.trial import TrialResult

CSV_FIELDS = ("controller", "condition", "command_hz", "position", "trials", "successes", "success_rate",
              "mean_task_time_s", "mean_handover_distance_cm", "mean_arrival_lead_s", "reached")


@dataclass(frozen=True)
class Cell:
    """The trials of one (column, row)."""

    column: tuple[str, str, float]  # controller, condition, command rate [Hz]
    row: str
    results: tuple[TrialResult, ...]

    @property
    def successes(self) -> int:
        return sum(r.success for r in self.results)

    @property
    def reached(self) -> int:
        return sum(r.first_success_s is not None for r in self.results)

    @property
    def rate(self) -> float:
        return self.successes / len(self.results)

    def mean(self, values: Sequence[float | None]) -> float | None:
        kept = [v for v in values if v is not None and np.isfinite(v)]
        return float(np.mean(kept)) if kept else None

    @property
    def failures(self) -> str:
        """The failed trials' kinds of failure with their counts, most common first ("" when none failed)."""
        return failure_counts(r.failure for r in self.results if not r.success)

    @property
    def task_time_s(self) -> float | None:
        return self.mean([r.task_time_s for r in self.results if r.success])

    @property
    def distance_cm(self) -> float | None:
        values = [None if r.handover_distance_m is None else 100 * r.handover_distance_m for r in self.results]
        return self.mean(values)

    @property
    def arrival_lead_s(self) -> float | None:
        return self.mean([r.arrival_lead_s for r in self.results])


def failure_counts(reasons: Iterable[str]) -> str:
    """Failure reasons counted by kind, the words before the ":" ("knocked over 3, ..."), most common first."""
    kinds = Counter(reason.split(":")[0] or "no reason given" for reason in reasons)
    return ", ".join(f"{kind} {count}" for kind, count in kinds.most_common())


def row_of(result: TrialResult) -> str:
    """The table row of a trial: its position, or "A→E" for a condition that moves the object from a fixed start."""
    condition = condition_for(result.spec.task, result.spec.condition)
    if condition.start is None:
        return result.spec.position
    return f"{condition.start}→{condition.events[0].params['to']}"


def cells(results: Sequence[TrialResult]) -> list[Cell]:
    """Results grouped by column and row, in the order first seen."""
    groups: dict[tuple[tuple[str, str, float], str], list[TrialResult]] = {}
    for r in results:
        groups.setdefault(((r.controller, r.spec.condition, r.spec.command_hz), row_of(r)), []).append(r)
    return [Cell(column, row, tuple(rs)) for (column, row), rs in groups.items()]


def to_csv(results: Sequence[TrialResult]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_FIELDS)
    for cell in cells(results):
        controller, condition, hz = cell.column
        writer.writerow([controller, condition, f"{hz:g}", cell.row, len(cell.results), cell.successes,
                         f"{cell.rate:.3f}", _fmt(cell.task_time_s, 2), _fmt(cell.distance_cm, 1),
                         _fmt(cell.arrival_lead_s, 2), cell.reached])
    return out.getvalue()


def to_markdown(results: Sequence[TrialResult], title: str = "Success rate [%]") -> str:
    """Success % (k/n) per position and column with an Ave. row, then the mean task time [s]."""
    all_cells = cells(results)
    columns = list(dict.fromkeys(c.column for c in all_cells))
    rows = list(dict.fromkeys(c.row for c in all_cells))
    by_key = {(c.column, c.row): c for c in all_cells}
    handover = any(r.spec.task == "handover" for r in results)
    heads = [f"{name} ({condition}, {hz:g} Hz)" for name, condition, hz in columns]
    lines = [f"**{title}**", "", "| Pos. | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for row in rows:
        lines.append(f"| {row} | " + " | ".join(_success(by_key.get((col, row))) for col in columns) + " |")
    lines.append("| Ave. | " + " | ".join(_average(by_key, col, rows) for col in columns) + " |")
    sections = [("Mean task time of the successful trials [s]", lambda c: _fmt(c.task_time_s, 1))]
    if any(c.reached > c.successes for c in all_cells):
        sections.append(("Trials that met the criterion at some check, kept or lost by the end (k/n)",
                         lambda c: f"{c.reached}/{len(c.results)}"))
    if any(c.successes < len(c.results) for c in all_cells):
        sections.append(("Why the other trials failed (kind of failure, trials)", lambda c: c.failures))
    if handover:
        sections += [("Mean hand-to-palm distance at the handover [cm]", lambda c: _fmt(c.distance_cm, 1)),
                     ("Mean arrival lead of the hand before (−) or after (+) the palm stops [s]",
                      lambda c: _fmt(c.arrival_lead_s, 2))]
    for heading, value in sections:
        lines += ["", f"**{heading}**", "", "| Pos. | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
        for row in rows:
            lines.append(f"| {row} | " + " | ".join(
                value(by_key[(col, row)]) if (col, row) in by_key else "" for col in columns) + " |")
    return "\n".join(lines) + "\n"


def _success(cell: Cell | None) -> str:
    return "" if cell is None else f"{100 * cell.rate:.0f} ({cell.successes}/{len(cell.results)})"


def _average(by_key: dict, column: tuple, rows: list[str]) -> str:
    present = [by_key[(column, row)] for row in rows if (column, row) in by_key]
    trials = sum(len(c.results) for c in present)
    successes = sum(c.successes for c in present)
    return f"{100 * successes / trials:.0f} ({successes}/{trials})" if trials else ""


def _fmt(value: float | None, digits: int) -> str:
    return "–" if value is None else f"{value:.{digits}f}"
